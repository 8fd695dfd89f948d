#include <fleetd/storage/schema.hpp>

#include <array>
#include <regex>
#include <string>
#include <vector>

namespace fleetd::storage {

namespace {

// Conventions: names are the keys (the world is name-based, and records must stay meaningful after the world
// changes); "" in a spec is NULL here so optional references can be foreign keys; `pos` keeps the order of
// the spec's vectors so a load returns exactly what was saved; JSON columns are checked with json_valid.
// Missions, plans and events refer to robots/places by name without foreign keys: a world import must not
// cascade into history.
constexpr std::string_view kV1 = R"sql(
CREATE TABLE world_meta (
  id   INTEGER PRIMARY KEY CHECK (id = 1),
  name TEXT NOT NULL
);

CREATE TABLE places (
  name           TEXT PRIMARY KEY,
  pos            INTEGER NOT NULL UNIQUE,
  type           TEXT NOT NULL,
  x              REAL NOT NULL,
  y              REAL NOT NULL,
  inside         TEXT REFERENCES places(name),
  requires_class TEXT,
  blocked        INTEGER NOT NULL DEFAULT 0 CHECK (blocked IN (0, 1)),
  CHECK (inside IS NULL OR inside <> name)
);
CREATE INDEX places_inside ON places(inside);

CREATE TABLE connections (
  from_place TEXT NOT NULL REFERENCES places(name),
  to_place   TEXT NOT NULL REFERENCES places(name),
  pos        INTEGER NOT NULL UNIQUE,
  distance   REAL NOT NULL CHECK (distance > 0),
  blocked    INTEGER NOT NULL DEFAULT 0 CHECK (blocked IN (0, 1)),
  PRIMARY KEY (from_place, to_place),
  CHECK (from_place <> to_place)
);
CREATE INDEX connections_to ON connections(to_place);

CREATE TABLE robots (
  name           TEXT PRIMARY KEY,
  pos            INTEGER NOT NULL UNIQUE,
  speed          REAL NOT NULL CHECK (speed > 0),
  can_go_through TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(can_go_through) AND json_type(can_go_through) = 'array'),
  can_use        TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(can_use) AND json_type(can_use) = 'array'),
  pick_up_ms     INTEGER NOT NULL CHECK (pick_up_ms >= 0),
  drop_off_ms    INTEGER NOT NULL CHECK (drop_off_ms >= 0),
  take_ms        INTEGER NOT NULL CHECK (take_ms >= 0),
  give_ms        INTEGER NOT NULL CHECK (give_ms >= 0),
  meet_ms        INTEGER NOT NULL CHECK (meet_ms >= 0),
  place          TEXT NOT NULL REFERENCES places(name),
  status         TEXT NOT NULL CHECK (status IN ('idle', 'busy', 'paused', 'out_of_service', 'lost'))
);
CREATE INDEX robots_place ON robots(place);

CREATE TABLE objects (
  name      TEXT PRIMARY KEY,
  pos       INTEGER NOT NULL UNIQUE,
  class     TEXT NOT NULL,
  place     TEXT REFERENCES places(name),
  used_by   TEXT REFERENCES robots(name),
  used_from TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(used_from) AND json_type(used_from) = 'array'),
  CHECK ((place IS NULL) <> (used_by IS NULL))
);
CREATE INDEX objects_place ON objects(place);
CREATE INDEX objects_used_by ON objects(used_by);

CREATE TABLE missions (
  id         TEXT PRIMARY KEY,
  type       TEXT NOT NULL CHECK (type IN ('delivery', 'guidance', 'surveillance', 'patrol', 'charging', 'goto')),
  spec       TEXT NOT NULL CHECK (json_valid(spec)),
  robot      TEXT,
  priority   INTEGER NOT NULL DEFAULT 0,
  status     TEXT NOT NULL CHECK (status IN ('queued', 'planning', 'planned', 'executing', 'completed', 'failed',
                                             'cancelled')),
  reason     TEXT NOT NULL DEFAULT '',
  created_at INTEGER NOT NULL,
  updated_at INTEGER NOT NULL
);
CREATE INDEX missions_created ON missions(created_at);
CREATE INDEX missions_status ON missions(status, created_at);
CREATE INDEX missions_robot ON missions(robot, created_at);
CREATE INDEX missions_type ON missions(type, created_at);
)sql";

// Plans keep their whole history: a new plan marks the previous current one superseded_by it. The leaf-level
// actions (what the dispatcher releases) are rows with an execution state; the coarse actions, robot groups,
// mission assignment, failures and statistics are JSON, read and written whole.
constexpr std::string_view kV2 = R"sql(
CREATE TABLE plans (
  id            INTEGER PRIMARY KEY,
  created_at    INTEGER NOT NULL,
  status        TEXT NOT NULL CHECK (status IN ('complete', 'partial', 'failed')),
  stats         TEXT NOT NULL CHECK (json_valid(stats)),
  robot_groups  TEXT NOT NULL CHECK (json_valid(robot_groups)),
  missions      TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(missions)),
  assignment    TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(assignment)),
  failures      TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(failures)),
  coarse        TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(coarse)),
  pddl          TEXT,
  superseded_by INTEGER REFERENCES plans(id),
  CHECK (superseded_by IS NULL OR superseded_by > id)
);
CREATE INDEX plans_current ON plans(id) WHERE superseded_by IS NULL;
CREATE INDEX plans_superseded_by ON plans(superseded_by);

CREATE TABLE plan_actions (
  plan_id     INTEGER NOT NULL REFERENCES plans(id),
  seq         INTEGER NOT NULL CHECK (seq >= 0),
  robot       TEXT NOT NULL,
  type        TEXT NOT NULL CHECK (type IN ('goto_place', 'pick_up', 'drop_off', 'charge', 'surveil', 'meet', 'guide',
                                            'visit', 'move', 'move_same', 'take', 'give', 'complete')),
  from_place  TEXT,
  place       TEXT,
  object      TEXT,
  start_ms    INTEGER NOT NULL CHECK (start_ms >= 0),
  duration_ms INTEGER NOT NULL CHECK (duration_ms >= 0),
  mission     TEXT,
  state       TEXT NOT NULL DEFAULT 'pending'
              CHECK (state IN ('pending', 'released', 'started', 'completed', 'failed', 'cancelled')),
  PRIMARY KEY (plan_id, seq)
) WITHOUT ROWID;
CREATE INDEX plan_actions_robot ON plan_actions(plan_id, robot, seq);
CREATE INDEX plan_actions_state ON plan_actions(plan_id, state);

CREATE TABLE events (
  seq     INTEGER PRIMARY KEY AUTOINCREMENT,
  at      INTEGER NOT NULL,
  kind    TEXT NOT NULL,
  payload TEXT NOT NULL CHECK (json_valid(payload))
);
)sql";

// The submission path writes a mission and its `queued` event: every b-tree it touches is a page in each
// commit's WAL write. So listings go in submission order (rowid) and need no created_at index; the filter
// indexes key on the value alone (SQLite appends the rowid, which gives that order within it), and the
// robot index leaves out the missions that name none. Events lose AUTOINCREMENT: it wrote sqlite_sequence on
// every insert, and with no event ever deleted a plain rowid key never reuses a seq either. Its second step,
// in C++, rewrites the CHECKs without IN lists (rewrite_in_list_checks).
constexpr std::string_view kV3 = R"sql(
DROP INDEX missions_created;
DROP INDEX missions_status;
DROP INDEX missions_robot;
DROP INDEX missions_type;
CREATE INDEX missions_status ON missions(status);
CREATE INDEX missions_robot ON missions(robot) WHERE robot IS NOT NULL;
CREATE INDEX missions_type ON missions(type);

CREATE TABLE events_v3 (
  seq     INTEGER PRIMARY KEY,
  at      INTEGER NOT NULL,
  kind    TEXT NOT NULL,
  payload TEXT NOT NULL CHECK (json_valid(payload))
);
INSERT INTO events_v3 (seq, at, kind, payload) SELECT seq, at, kind, payload FROM events ORDER BY seq;
DROP TABLE events;
ALTER TABLE events_v3 RENAME TO events;
)sql";

// Schema 3, second part. A CHECK (x IN ('a', 'b', 'c')) makes SQLite build an ephemeral table of the list on
// every INSERT and on every UPDATE of x (EXPLAIN shows OpenEphemeral): a b-tree opened, filled and freed per
// row, about a quarter of a mission submission's instructions. The same check as (x = 'a' OR x = 'b' ...) is
// plain comparisons. Only the CHECK text changes, never what is on disk, so this is SQLite's documented
// writable_schema procedure (lang_altertable.html, "Making Other Kinds Of Table Schema Changes") rather
// than rebuilding tables that foreign keys point at.
void rewrite_in_list_checks(Database& db) {
  static const std::regex in_list(R"((\w+) IN \(([^()]*)\))");
  std::vector<std::pair<std::string, std::string>> changed;  // table, new sql
  {
    auto st = db.prepare("SELECT name, sql FROM sqlite_schema WHERE type = 'table' AND sql LIKE '% IN (%'");
    while (st.step()) {
      const std::string sql = st.text(1);
      std::string out;
      auto last = sql.cbegin();
      for (std::sregex_iterator it(sql.begin(), sql.end(), in_list), end; it != end; ++it) {
        const auto& m = *it;
        std::vector<std::string> values;
        static const std::regex item(R"(\s*('[^']*'|-?\d+)\s*(,|$))");
        const std::string list = m[2].str();
        for (std::sregex_iterator v(list.begin(), list.end(), item), vend; v != vend; ++v)
          values.push_back((*v)[1].str());
        out.append(last, m[0].first);
        if (values.size() <= 2) {
          out += m[0].str();  // SQLite compares two values directly
        } else {
          out += "(";
          for (std::size_t i = 0; i < values.size(); ++i) out += (i ? " OR " : "") + m[1].str() + " = " + values[i];
          out += ")";
        }
        last = m[0].second;
      }
      out.append(last, sql.cend());
      if (out != sql) changed.emplace_back(st.text(0), out);
    }
  }
  if (changed.empty()) return;
  std::int64_t version = 0;
  {
    auto st = db.prepare("PRAGMA schema_version");
    if (st.step()) version = st.int64(0);
  }
  db.exec("PRAGMA writable_schema = ON");
  for (const auto& [table, sql] : changed) {
    auto st = db.prepare("UPDATE sqlite_schema SET sql = ? WHERE type = 'table' AND name = ?");
    st.bind(1, sql).bind(2, table);
    st.run();
  }
  db.exec("PRAGMA schema_version = " + std::to_string(version + 1));  // every connection reloads the schema
  db.exec("PRAGMA writable_schema = OFF");
  auto check = db.prepare("PRAGMA integrity_check");
  const std::string verdict = check.step() ? check.text(0) : std::string("no answer");
  if (verdict != "ok") throw Error(0, "schema 3: integrity check after rewriting the CHECKs: " + verdict);
}

// Schema 4: a staged plan, and a plans row that stays small. A re-plan of a large fleet writes its ~120,000
// action rows while the plan it replaces still runs, in short transactions of its own (Store::stage_plan),
// and the kernel makes it current in one small write (activate_plan). Until then it is not listed, read or
// current; a restart deletes it. That write (and superseding the old plan) rewrites a plans row: with the
// coarse actions in it as JSON (6 MB at 1,000 robots) each took ~80 ms, and staging could not split it. So
// the coarse actions become rows like the leaf ones (plan_coarse), and the other JSON parts move to
// plan_bodies, written once and never updated. No query reads plan_actions by robot: its index goes (every
// staged row wrote it).
constexpr std::string_view kV4 = R"sql(
CREATE TABLE plan_bodies (
  plan_id      INTEGER PRIMARY KEY REFERENCES plans(id),
  robot_groups TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(robot_groups)),
  missions     TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(missions)),
  assignment   TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(assignment)),
  failures     TEXT NOT NULL DEFAULT '[]' CHECK (json_valid(failures)),
  pddl         TEXT
);
INSERT INTO plan_bodies (plan_id, robot_groups, missions, assignment, failures, pddl)
  SELECT id, robot_groups, missions, assignment, failures, pddl FROM plans ORDER BY id;

CREATE TABLE plan_coarse (
  plan_id     INTEGER NOT NULL REFERENCES plans(id),
  seq         INTEGER NOT NULL CHECK (seq >= 0),
  robot       TEXT NOT NULL,
  type        TEXT NOT NULL,
  from_place  TEXT,
  place       TEXT,
  object      TEXT,
  start_ms    INTEGER NOT NULL,
  duration_ms INTEGER NOT NULL,
  mission     TEXT,
  state       TEXT NOT NULL DEFAULT 'pending',
  PRIMARY KEY (plan_id, seq)
) WITHOUT ROWID;
INSERT INTO plan_coarse (plan_id, seq, robot, type, from_place, place, object, start_ms, duration_ms, mission, state)
  SELECT p.id, CAST(j.key AS INTEGER), json_extract(j.value, '$.robot'), json_extract(j.value, '$.type'),
         NULLIF(json_extract(j.value, '$.from'), ''), NULLIF(json_extract(j.value, '$.place'), ''),
         NULLIF(json_extract(j.value, '$.object'), ''), json_extract(j.value, '$.start_ms'),
         json_extract(j.value, '$.duration_ms'), NULLIF(json_extract(j.value, '$.mission'), ''),
         COALESCE(json_extract(j.value, '$.state'), 'pending')
  FROM plans p, json_each(p.coarse) j ORDER BY p.id, CAST(j.key AS INTEGER);

ALTER TABLE plans DROP COLUMN robot_groups;
ALTER TABLE plans DROP COLUMN missions;
ALTER TABLE plans DROP COLUMN assignment;
ALTER TABLE plans DROP COLUMN failures;
ALTER TABLE plans DROP COLUMN coarse;
ALTER TABLE plans DROP COLUMN pddl;
ALTER TABLE plans ADD COLUMN staged INTEGER NOT NULL DEFAULT 0 CHECK (staged = 0 OR staged = 1);
CREATE INDEX plans_staged ON plans(id) WHERE staged = 1;
DROP INDEX plan_actions_robot;
)sql";

constexpr std::array<Migration, 4> kMigrations{
    {{kV1, nullptr}, {kV2, nullptr}, {kV3, rewrite_in_list_checks}, {kV4, nullptr}}};

int read_version(Database& db) {
  auto st = db.prepare("PRAGMA user_version");
  return st.step() ? static_cast<int>(st.int64(0)) : 0;
}

}  // namespace

std::span<const Migration> migrations() { return kMigrations; }
int latest_schema_version() { return static_cast<int>(kMigrations.size()); }
int schema_version(Database& db) { return read_version(db); }

int migrate(Database& db, int target) {
  if (target < 0 || target > latest_schema_version())
    throw Error(0, "migrate: no schema version " + std::to_string(target) + " (latest is " +
                       std::to_string(latest_schema_version()) + ")");
  int applied = 0;
  for (;;) {
    Transaction tx(db);
    // Read under the write lock: a second process opening the same file waits here, then sees our work.
    const int version = read_version(db);
    if (version > latest_schema_version())
      throw Error(0, "database " + db.path() + " has schema version " + std::to_string(version) +
                         ", newer than this fleetd (" + std::to_string(latest_schema_version()) + ")");
    if (version >= target) return applied;
    const auto& m = kMigrations[static_cast<std::size_t>(version)];
    db.exec(m.sql);
    if (m.then != nullptr) m.then(db);
    db.exec("PRAGMA user_version = " + std::to_string(version + 1));
    tx.commit();
    ++applied;
  }
}

}  // namespace fleetd::storage
