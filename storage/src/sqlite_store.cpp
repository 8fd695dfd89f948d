#include <fleetd/storage/sqlite_store.hpp>

#include <fleetd/storage/schema.hpp>

#include "codec.hpp"

#include <pthread.h>
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <thread>
#include <type_traits>

namespace fleetd::storage {

namespace {

/// Runs f and re-throws a SQLite error with the element it was about in front, so "FOREIGN KEY constraint
/// failed" says where. `context` is a string, or a function that makes one only then (the hot paths do not
/// build a message for every row).
template <class C, class F>
void with_context(C&& context, F&& f) {
  try {
    f();
  } catch (const Error& e) {
    if constexpr (std::is_invocable_v<C>) {
      throw Error(e.extended_code(), context() + ": " + e.what());
    } else {
      throw Error(e.extended_code(), context + ": " + e.what());
    }
  }
}

std::int64_t system_now_ms() {
  using namespace std::chrono;
  return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

constexpr std::string_view kMissionColumns = "spec, status, reason, created_at, updated_at";

MissionRecord read_mission(const Statement& st) {
  MissionRecord m;
  m.spec = codec::mission_from_json(st.text(0));
  m.status = st.text(1);
  m.reason = st.text(2);
  m.created_at_ms = st.int64(3);
  m.updated_at_ms = st.int64(4);
  return m;
}

core::PlanStatus read_plan_status(const std::string& s) {
  if (auto st = plan_status_from_string(s)) return *st;
  throw Error(0, "stored plan has unknown status '" + s + "'");
}

class SqliteStore final : public Store {
 public:
  SqliteStore(const std::string& path, StoreOptions options)
      : db_(path, options.database), now_(options.now_ms ? std::move(options.now_ms) : system_now_ms),
        database_options_(options.database) {
    migrate(db_);
    // SQLite checkpoints the WAL in the commit that fills it (~1,000 pages), on the committing thread with
    // the connection held: the kernel's units (and anyone waiting for the connection) would wait while it
    // copies pages and syncs the file. Instead the commit only says so, and a thread of the store's own
    // checkpoints from a second connection (PASSIVE: writers go on meanwhile). Not for ":memory:".
    if (db_.path() != ":memory:" && !db_.path().empty() && db_.journal_mode() == "wal")
      sqlite3_wal_hook(db_.handle(), &SqliteStore::on_wal_commit, this);
  }

  ~SqliteStore() override {
    {
      std::lock_guard lk(checkpoint_mu_);
      checkpoint_stop_ = true;
    }
    checkpoint_cv_.notify_all();
    if (checkpoint_thread_.joinable()) checkpoint_thread_.join();
    sqlite3_wal_hook(db_.handle(), nullptr, nullptr);
  }
  SqliteStore(const SqliteStore&) = delete;
  SqliteStore& operator=(const SqliteStore&) = delete;

  // ------------------------------------------------------------------ world

  void save_world(const core::WorldSpec& w) override {
    auto lock = guard();
    open_batch();
    Transaction tx(db_);
    // Children before parents; leaves' `inside` is cleared first so deleting places never trips the self-FK.
    db_.exec(
        "DELETE FROM objects; DELETE FROM robots; DELETE FROM connections; UPDATE places SET inside = NULL;"
        "DELETE FROM places; DELETE FROM world_meta;");
    db_.cached("INSERT INTO world_meta (id, name) VALUES (1, ?)").bind(1, w.name).run();

    // Places in two passes so a leaf may precede its stem in the spec: rows first, then `inside`.
    auto ins_place =
        db_.cached("INSERT INTO places (name, pos, type, x, y, requires_class, blocked) VALUES (?, ?, ?, ?, ?, ?, ?)");
    for (std::size_t i = 0; i < w.places.size(); ++i) {
      const auto& p = w.places[i];
      with_context("save_world: place '" + p.name + "'", [&] {
        ins_place.reset();
        ins_place.bind(1, p.name).bind(2, i).bind(3, p.type).bind(4, p.position.x).bind(5, p.position.y);
        ins_place.bind_text_or_null(6, p.requires_class).bind(7, p.blocked);
        ins_place.run();
      });
    }
    auto set_inside = db_.cached("UPDATE places SET inside = ? WHERE name = ?");
    for (const auto& p : w.places) {
      if (p.inside.empty()) continue;
      with_context("save_world: place '" + p.name + "' inside '" + p.inside + "'", [&] {
        set_inside.reset();
        set_inside.bind(1, p.inside).bind(2, p.name).run();
      });
    }

    auto ins_conn =
        db_.cached("INSERT INTO connections (from_place, to_place, pos, distance, blocked) VALUES (?, ?, ?, ?, ?)");
    for (std::size_t i = 0; i < w.connections.size(); ++i) {
      const auto& c = w.connections[i];
      with_context("save_world: connection " + c.from + "-" + c.to, [&] {
        ins_conn.reset();
        ins_conn.bind(1, c.from).bind(2, c.to).bind(3, i).bind(4, c.distance).bind(5, c.blocked).run();
      });
    }

    auto ins_robot = db_.cached(
        "INSERT INTO robots (name, pos, speed, can_go_through, can_use, pick_up_ms, drop_off_ms, take_ms, give_ms,"
        " meet_ms, place, status) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    for (std::size_t i = 0; i < w.robots.size(); ++i) {
      const auto& r = w.robots[i];
      with_context("save_world: robot '" + r.name + "'", [&] {
        ins_robot.reset();
        ins_robot.bind(1, r.name).bind(2, i).bind(3, r.speed);
        ins_robot.bind(4, codec::strings_to_json(r.can_go_through)).bind(5, codec::strings_to_json(r.can_use));
        ins_robot.bind(6, r.times.pick_up).bind(7, r.times.drop_off).bind(8, r.times.take);
        ins_robot.bind(9, r.times.give).bind(10, r.times.meet);
        ins_robot.bind(11, r.place).bind(12, core::to_string(r.status));
        ins_robot.run();
      });
    }

    auto ins_object =
        db_.cached("INSERT INTO objects (name, pos, class, place, used_by, used_from) VALUES (?, ?, ?, ?, ?, ?)");
    for (std::size_t i = 0; i < w.objects.size(); ++i) {
      const auto& o = w.objects[i];
      with_context("save_world: object '" + o.name + "'", [&] {
        ins_object.reset();
        ins_object.bind(1, o.name).bind(2, i).bind(3, o.cls);
        ins_object.bind_text_or_null(4, o.place).bind_text_or_null(5, o.used_by);
        ins_object.bind(6, codec::strings_to_json(o.used_from));
        ins_object.run();
      });
    }
    tx.commit();
  }

  std::optional<core::WorldSpec> load_world() override {
    auto lock = guard();
    Transaction snapshot(db_, TransactionMode::deferred);
    core::WorldSpec w;
    {
      auto st = db_.cached("SELECT name FROM world_meta WHERE id = 1");
      if (!st.step()) return std::nullopt;
      w.name = st.text(0);
    }
    {
      auto st = db_.cached("SELECT name, type, x, y, inside, requires_class, blocked FROM places ORDER BY pos");
      while (st.step())
        w.places.push_back(
            {st.text(0), st.text(1), {st.real(2), st.real(3)}, st.text(4), st.text(5), st.int64(6) != 0});
    }
    {
      auto st = db_.cached("SELECT from_place, to_place, distance, blocked FROM connections ORDER BY pos");
      while (st.step()) w.connections.push_back({st.text(0), st.text(1), st.real(2), st.int64(3) != 0});
    }
    {
      auto st = db_.cached(
          "SELECT name, speed, can_go_through, can_use, pick_up_ms, drop_off_ms, take_ms, give_ms, meet_ms, place,"
          " status FROM robots ORDER BY pos");
      while (st.step()) {
        core::RobotSpec r;
        r.name = st.text(0);
        r.speed = st.real(1);
        r.can_go_through = codec::strings_from_json(st.text(2));
        r.can_use = codec::strings_from_json(st.text(3));
        r.times = {st.int64(4), st.int64(5), st.int64(6), st.int64(7), st.int64(8)};
        r.place = st.text(9);
        const auto status = st.text(10);
        auto s = core::robot_status_from_string(status);
        if (!s) throw Error(0, "stored robot " + r.name + " has unknown status '" + status + "'");
        r.status = *s;
        w.robots.push_back(std::move(r));
      }
    }
    {
      auto st = db_.cached("SELECT name, class, place, used_by, used_from FROM objects ORDER BY pos");
      while (st.step())
        w.objects.push_back({st.text(0), st.text(1), st.text(2), st.text(3), codec::strings_from_json(st.text(4))});
    }
    snapshot.commit();
    return w;
  }

  bool set_robot_state(std::string_view robot, std::string_view place, core::RobotStatus status) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached("UPDATE robots SET place = ?, status = ? WHERE name = ?");
    st.bind(1, place).bind(2, core::to_string(status)).bind(3, robot);
    return run_in_context([&] { return "set_robot_state " + std::string(robot); }, st) > 0;
  }

  bool set_connection_blocked(std::string_view from, std::string_view to, bool blocked) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached(
        "UPDATE connections SET blocked = :blocked"
        " WHERE (from_place = :a AND to_place = :b) OR (from_place = :b AND to_place = :a)");
    st.bind(":blocked", blocked).bind(":a", from).bind(":b", to);
    return st.run() > 0;
  }

  bool set_place_blocked(std::string_view place, bool blocked) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached("UPDATE places SET blocked = ? WHERE name = ?");
    st.bind(1, blocked).bind(2, place);
    return st.run() > 0;
  }

  bool set_object_location(std::string_view object, std::string_view place, std::string_view used_by) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached("UPDATE objects SET place = ?, used_by = ? WHERE name = ?");
    st.bind_text_or_null(1, place).bind_text_or_null(2, used_by).bind(3, object);
    return run_in_context([&] { return "set_object_location " + std::string(object); }, st) > 0;
  }

  // ------------------------------------------------------------------ missions

  using Store::insert_missions;
  std::vector<std::int64_t> insert_missions(const std::vector<MissionRecord>& missions,
                                            const std::vector<NewEvent>& events) override {
    auto lock = guard();
    open_batch();
    const auto now = now_();
    Transaction tx(db_);
    auto st = db_.cached(
        "INSERT INTO missions (id, type, spec, robot, priority, status, reason, created_at, updated_at)"
        " VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)");
    for (const auto& m : missions) {
      with_context(
          [&] { return "insert_missions: mission '" + m.spec.id + "'"; },
          [&] {
            const auto created = m.created_at_ms != 0 ? m.created_at_ms : now;
            st.reset();
            st.bind(1, m.spec.id).bind(2, core::to_string(m.spec.type)).bind(3, codec::mission_to_json(m.spec));
            st.bind_text_or_null(4, m.spec.robot).bind(5, m.spec.priority).bind(6, m.status).bind(7, m.reason);
            st.bind(8, created).bind(9, m.updated_at_ms != 0 ? m.updated_at_ms : created);
            st.run();
          });
    }
    std::vector<std::int64_t> seqs;
    for (const auto& e : events) seqs.push_back(insert_event(e.kind, e.payload));
    tx.commit();
    return seqs;
  }

  bool update_mission_status(std::string_view id, std::string_view status, std::string_view reason) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached("UPDATE missions SET status = ?, reason = ?, updated_at = ? WHERE id = ?");
    st.bind(1, status).bind(2, reason).bind(3, now_()).bind(4, id);
    return run_in_context([&] { return "update_mission_status " + std::string(id); }, st) > 0;
  }

  void update_mission_statuses(const std::vector<MissionStatusUpdate>& updates) override {
    auto lock = guard();
    open_batch();
    Transaction tx(db_);
    apply_status_updates(updates);
    tx.commit();
  }

  std::optional<MissionRecord> get_mission(std::string_view id) override {
    auto lock = guard();
    auto st = db_.cached("SELECT " + std::string(kMissionColumns) + " FROM missions WHERE id = ?");
    st.bind(1, id);
    if (!st.step()) return std::nullopt;
    return read_mission(st);
  }

  std::vector<bool> missions_exist(const std::vector<std::string>& ids) override {
    auto lock = guard();
    std::vector<bool> out;
    out.reserve(ids.size());
    auto st = db_.cached("SELECT 1 FROM missions WHERE id = ?");
    for (const auto& id : ids) {
      st.reset();
      st.bind(1, id);
      out.push_back(st.step());
    }
    return out;
  }

  MissionPage list_missions(const MissionFilter& filter, std::int64_t limit, std::int64_t offset) override {
    auto lock = guard();
    // Only the set filters go into the WHERE clause, so each query can use its index.
    std::string where = " WHERE 1 = 1";
    if (filter.status) where += " AND status = :status";
    if (filter.robot) where += " AND robot = :robot";
    if (filter.type) where += " AND type = :type";
    auto bind_filter = [&](Statement& st) {
      if (filter.status) st.bind(":status", *filter.status);
      if (filter.robot) st.bind(":robot", *filter.robot);
      if (filter.type) st.bind(":type", core::to_string(*filter.type));
    };
    Transaction snapshot(db_, TransactionMode::deferred);  // the count and the page see the same rows
    MissionPage page;
    {
      auto st = db_.cached("SELECT COUNT(*) FROM missions" + where);
      bind_filter(st);
      if (st.step()) page.total = st.int64(0);
    }
    {
      auto st = db_.cached("SELECT " + std::string(kMissionColumns) + " FROM missions" + where +
                           " ORDER BY rowid LIMIT :limit OFFSET :offset");
      bind_filter(st);
      st.bind(":limit", limit).bind(":offset", offset < 0 ? 0 : offset);
      while (st.step()) page.missions.push_back(read_mission(st));
    }
    snapshot.commit();
    return page;
  }

  std::vector<MissionRecord> missions_with_status(const std::vector<std::string>& statuses) override {
    auto lock = guard();
    std::vector<MissionRecord> out;
    if (statuses.empty()) return out;
    std::string in;
    for (std::size_t i = 0; i < statuses.size(); ++i) in += i == 0 ? "?" : ", ?";
    auto st = db_.cached("SELECT " + std::string(kMissionColumns) + " FROM missions WHERE status IN (" + in +
                         ") ORDER BY rowid");
    for (std::size_t i = 0; i < statuses.size(); ++i) st.bind(static_cast<int>(i + 1), statuses[i]);
    while (st.step()) out.push_back(read_mission(st));
    return out;
  }

  // ------------------------------------------------------------------ plans

  using Store::save_plan;
  std::int64_t save_plan(const PlanRecord& plan, const std::vector<MissionStatusUpdate>& mission_updates) override {
    auto lock = guard();
    open_batch();
    Transaction tx(db_);
    const auto id = insert_plan_row(plan, false);
    supersede_all_but(id);
    insert_action_rows(id, plan.actions, 0, plan.actions.size());
    insert_action_rows(id, plan.coarse, 0, plan.coarse.size(), Level::coarse);
    apply_status_updates(mission_updates);
    tx.commit();
    return id;
  }

  std::int64_t stage_plan(const PlanRecord& plan) override {
    std::int64_t id = 0;
    if (owns_batch() || pending().depth > 0)
      throw Error(0, "stage_plan inside a batch: a staged plan is written in its own transactions");
    {
      auto lock = guard();
      Transaction tx(db_);
      id = insert_plan_row(plan, true);
      tx.commit();
    }
    // short transactions, and between them a batch that waits for the connection goes first
    constexpr std::size_t kRowsPerTransaction = 64;  // about a millisecond each
    const auto leaf = plan.actions.size(), all = leaf + plan.coarse.size();
    for (std::size_t from = 0; from < all; from += kRowsPerTransaction) {
      while (batches_waiting_.load(std::memory_order_acquire) > 0) std::this_thread::yield();
      auto lock = guard();
      Transaction tx(db_);
      const auto to = std::min(all, from + kRowsPerTransaction);
      if (from < leaf) insert_action_rows(id, plan.actions, from, std::min(to, leaf));
      if (to > leaf) insert_action_rows(id, plan.coarse, std::max(from, leaf) - leaf, to - leaf, Level::coarse);
      tx.commit();
    }
    return id;
  }

  void activate_plan(std::int64_t id, std::int64_t created_at_ms) override {
    auto lock = guard();
    open_batch();
    Transaction tx(db_);
    auto st = db_.cached("UPDATE plans SET staged = 0, created_at = ? WHERE id = ? AND staged = 1");
    st.bind(1, created_at_ms != 0 ? created_at_ms : now_()).bind(2, id);
    if (st.run() == 0) throw Error(0, "activate_plan: no staged plan " + std::to_string(id));
    auto newer = db_.cached("SELECT id FROM plans WHERE id > ? AND staged = 0 AND superseded_by IS NULL LIMIT 1");
    newer.bind(1, id);
    if (newer.step())
      throw Error(0, "activate_plan: plan " + std::to_string(id) + " is older than the current plan " +
                         std::to_string(newer.int64(0)));
    supersede_all_but(id);
    tx.commit();
  }

  bool discard_staged_plan(std::int64_t id) override {
    auto lock = guard();
    open_batch();
    Transaction tx(db_);
    auto is_staged = db_.cached("SELECT 1 FROM plans WHERE id = ? AND staged = 1");
    is_staged.bind(1, id);
    if (!is_staged.step()) return false;
    is_staged.reset();
    db_.cached("DELETE FROM plan_actions WHERE plan_id = ?").bind(1, id).run();
    db_.cached("DELETE FROM plan_coarse WHERE plan_id = ?").bind(1, id).run();
    db_.cached("DELETE FROM plan_bodies WHERE plan_id = ?").bind(1, id).run();
    db_.cached("DELETE FROM plans WHERE id = ?").bind(1, id).run();
    tx.commit();
    return true;
  }

  std::int64_t discard_staged_plans() override {
    auto lock = guard();
    open_batch();
    Transaction tx(db_);
    db_.cached("DELETE FROM plan_actions WHERE plan_id IN (SELECT id FROM plans WHERE staged = 1)").run();
    db_.cached("DELETE FROM plan_coarse WHERE plan_id IN (SELECT id FROM plans WHERE staged = 1)").run();
    db_.cached("DELETE FROM plan_bodies WHERE plan_id IN (SELECT id FROM plans WHERE staged = 1)").run();
    const auto n = db_.cached("DELETE FROM plans WHERE staged = 1").run();
    tx.commit();
    return n;
  }

  std::optional<PlanRecord> current_plan() override {
    auto lock = guard();
    Transaction snapshot(db_, TransactionMode::deferred);
    auto st = db_.cached("SELECT id FROM plans WHERE superseded_by IS NULL AND staged = 0 ORDER BY id DESC LIMIT 1");
    if (!st.step()) return std::nullopt;
    auto plan = read_plan(st.int64(0));
    snapshot.commit();
    return plan;
  }

  std::optional<PlanRecord> get_plan(std::int64_t id) override {
    auto lock = guard();
    Transaction snapshot(db_, TransactionMode::deferred);
    auto plan = read_plan(id);
    snapshot.commit();
    return plan;
  }

  PlanPage list_plans(std::int64_t limit, std::int64_t offset) override {
    auto lock = guard();
    Transaction snapshot(db_, TransactionMode::deferred);
    PlanPage page;
    {
      auto st = db_.cached("SELECT COUNT(*) FROM plans WHERE staged = 0");
      if (st.step()) page.total = st.int64(0);
    }
    auto st = db_.cached(
        "SELECT p.id, p.created_at, p.status, p.stats, p.superseded_by,"
        " (SELECT COUNT(*) FROM plan_actions a WHERE a.plan_id = p.id)"
        " FROM plans p WHERE p.staged = 0 ORDER BY p.id DESC LIMIT ? OFFSET ?");
    st.bind(1, limit).bind(2, offset < 0 ? 0 : offset);
    while (st.step()) {
      PlanSummary s;
      s.id = st.int64(0);
      s.created_at_ms = st.int64(1);
      s.status = read_plan_status(st.text(2));
      s.stats = codec::stats_from_json(st.text(3));
      s.superseded_by = st.optional_int64(4);
      s.action_count = static_cast<std::size_t>(st.int64(5));
      page.plans.push_back(s);
    }
    snapshot.commit();
    return page;
  }

  bool update_action_state(std::int64_t plan_id, std::int64_t seq, std::string_view state) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached("UPDATE plan_actions SET state = ? WHERE plan_id = ? AND seq = ?");
    st.bind(1, state).bind(2, plan_id).bind(3, seq);
    return run_in_context(
               [&] { return "update_action_state plan " + std::to_string(plan_id) + " action " + std::to_string(seq); },
               st) > 0;
  }

  std::int64_t cancel_pending_actions(std::int64_t plan_id) override {
    auto lock = guard();
    open_batch();
    auto st = db_.cached("UPDATE plan_actions SET state = 'cancelled' WHERE plan_id = ? AND state = 'pending'");
    st.bind(1, plan_id);
    return run_in_context([&] { return "cancel_pending_actions plan " + std::to_string(plan_id); }, st);
  }

  // ------------------------------------------------------------------ events

  std::int64_t append_event(std::string_view kind, std::string_view json_payload) override {
    auto lock = guard();
    open_batch();
    return insert_event(kind, json_payload);
  }

  // A batch holds the connection from its first call, not from begin_batch(): a unit of work that never
  // touches the store (a robot's heartbeat) never waits for another thread's transaction (stage_plan's).
  void begin_batch() override {
    if (owns_batch()) {
      ++batch_depth_;  // nested in the batch that holds the connection
      return;
    }
    ++pending().depth;  // the transaction begins with the batch's first write (a batch of reads costs nothing)
  }

  void commit_batch() override {
    if (auto& p = pending(); p.depth > 0) {  // the batch never touched the store
      if (--p.depth > 0) return;
      if (std::exchange(p.doomed, false))
        throw Error(0, "a nested unit of work was rolled back: nothing of the batch is stored");
      return;
    }
    if (!owns_batch()) throw Error(0, "commit_batch without begin_batch");
    if (--batch_depth_ > 0) return;
    struct Release {
      SqliteStore& s;
      ~Release() { s.release_batch(); }
    } release{*this};
    const bool doomed = std::exchange(batch_doomed_, false);
    if (!batch_open_) {
      if (doomed) throw Error(0, "a nested unit of work was rolled back: nothing of the batch is stored");
      return;
    }
    batch_open_ = false;
    if (doomed) {
      Transaction::rollback_open(db_);
      throw Error(0, "a nested unit of work was rolled back: nothing of the batch is stored");
    }
    try {
      db_.cached("COMMIT").run();
    } catch (...) {
      Transaction::rollback_open(db_);
      throw;
    }
  }

  void rollback_batch() override {
    if (auto& p = pending(); p.depth > 0) {
      if (--p.depth > 0) {
        p.doomed = true;
        return;
      }
      p.doomed = false;
      return;
    }
    if (!owns_batch()) throw Error(0, "rollback_batch without begin_batch");
    if (--batch_depth_ > 0) {
      batch_doomed_ = true;
      return;
    }
    struct Release {
      SqliteStore& s;
      ~Release() { s.release_batch(); }
    } release{*this};
    batch_doomed_ = false;
    if (!std::exchange(batch_open_, false)) return;
    Transaction::rollback_open(db_);
  }

  std::vector<EventRecord> events_since(std::int64_t after, std::int64_t limit) override {
    auto lock = guard();
    auto st = db_.cached("SELECT seq, at, kind, payload FROM events WHERE seq > ? ORDER BY seq LIMIT ?");
    st.bind(1, after).bind(2, limit);
    std::vector<EventRecord> out;
    while (st.step()) out.push_back({st.int64(0), st.int64(1), st.text(2), st.text(3)});
    return out;
  }

 private:
  static constexpr int kCheckpointFrames = 1000;  // SQLite's own autocheckpoint threshold
  // SQLite starts the WAL over only once a checkpoint has caught up with the writer. Under writes that never
  // pause, one on another connection may never catch up, and the WAL would grow without bound: past this,
  // the committing thread checkpoints inline as SQLite would (the thread did most of the copying already).
  static constexpr int kInlineCheckpointFrames = 8 * kCheckpointFrames;

  // After each commit of db_, on the committing thread (which holds mu_): once per kCheckpointFrames new
  // frames, as SQLite's own autocheckpoint, wake the checkpoint thread.
  static int on_wal_commit(void* self, sqlite3* db, const char* name, int frames) {
    auto& s = *static_cast<SqliteStore*>(self);
    if (frames < s.wal_frames_seen_) s.next_checkpoint_at_ = kCheckpointFrames;  // the WAL started over
    s.wal_frames_seen_ = frames;
    if (frames >= kInlineCheckpointFrames) {
      (void)sqlite3_wal_checkpoint_v2(db, name, SQLITE_CHECKPOINT_PASSIVE, nullptr, nullptr);
      return SQLITE_OK;
    }
    if (frames >= s.next_checkpoint_at_) {
      s.next_checkpoint_at_ = frames + kCheckpointFrames;
      s.want_checkpoint();
    }
    return SQLITE_OK;
  }

  void want_checkpoint() {
    {
      std::lock_guard lk(checkpoint_mu_);
      if (checkpoint_stop_) return;
      checkpoint_wanted_ = true;
      if (!checkpoint_thread_.joinable()) checkpoint_thread_ = std::thread([this] { checkpoint_loop(); });
    }
    checkpoint_cv_.notify_one();
  }

  void checkpoint_loop() {
    pthread_setname_np(pthread_self(), "fleetd-ckpt");
    std::unique_ptr<Database> conn;
    std::unique_lock lk(checkpoint_mu_);
    while (true) {
      checkpoint_cv_.wait(lk, [this] { return checkpoint_stop_ || checkpoint_wanted_; });
      if (checkpoint_stop_) return;
      checkpoint_wanted_ = false;
      lk.unlock();
      try {
        if (!conn) conn = std::make_unique<Database>(db_.path(), database_options_);
        conn->exec("PRAGMA wal_checkpoint(PASSIVE)");
      } catch (const Error&) {  // NOLINT(bugprone-empty-catch): the next commit past the threshold asks again
      }
      lk.lock();
    }
  }

  // A batch begun on this thread that has not touched the store yet (per store: a thread may use two).
  struct PendingBatch {
    const SqliteStore* store = nullptr;
    int depth = 0;
    bool doomed = false;
  };
  PendingBatch& pending() {
    thread_local std::vector<PendingBatch> batches;
    for (auto& b : batches)
      if (b.store == this) return b;
    for (auto& b : batches)
      if (b.depth == 0) {
        b = {this, 0, false};
        return b;
      }
    batches.push_back({this, 0, false});
    return batches.back();
  }

  [[nodiscard]] bool owns_batch() const {
    return batch_owner_.load(std::memory_order_acquire) == std::this_thread::get_id();
  }

  // Every call takes the connection through here. A batch of this thread that has not touched the store
  // yet takes it now, and holds it (one lock level of its own) until its commit or rollback.
  std::unique_lock<std::recursive_mutex> guard() {
    if (auto& p = pending(); p.depth > 0) {
      batches_waiting_.fetch_add(1, std::memory_order_acq_rel);
      mu_.lock();
      batches_waiting_.fetch_sub(1, std::memory_order_acq_rel);
      batch_owner_.store(std::this_thread::get_id(), std::memory_order_release);
      batch_depth_ = std::exchange(p.depth, 0);
      batch_doomed_ = std::exchange(p.doomed, false);
    }
    return std::unique_lock(mu_);
  }

  // The outermost batch ended: the connection is free for other threads.
  void release_batch() {
    batch_owner_.store(std::thread::id{}, std::memory_order_release);
    mu_.unlock();
  }

  // Caller holds mu_ (and, inside a batch, has opened it).
  std::int64_t insert_event(std::string_view kind, std::string_view json_payload) {
    auto st = db_.cached("INSERT INTO events (at, kind, payload) VALUES (?, ?, ?)");
    st.bind(1, now_()).bind(2, kind).bind(3, json_payload);
    run_in_context([&] { return "append_event " + std::string(kind); }, st);
    return db_.last_insert_rowid();
  }

  // Caller holds mu_ and is about to write: inside a batch, its transaction must be open.
  void open_batch() {
    if (batch_depth_ == 0 || batch_open_) return;
    db_.cached("BEGIN IMMEDIATE").run();
    batch_open_ = true;
  }

  template <class C>
  static std::int64_t run_in_context(C&& context, Statement& st) {
    std::int64_t changed = 0;
    with_context(context, [&] { changed = st.run(); });
    return changed;
  }

  // Caller holds mu_ and a write transaction.
  std::int64_t insert_plan_row(const PlanRecord& plan, bool staged) {
    auto ins = db_.cached("INSERT INTO plans (created_at, status, stats, staged) VALUES (?, ?, ?, ?)");
    ins.bind(1, plan.created_at_ms != 0 ? plan.created_at_ms : now_()).bind(2, core::to_string(plan.status));
    ins.bind(3, codec::stats_to_json(plan.stats)).bind(4, staged ? 1 : 0);
    ins.run();
    const auto id = db_.last_insert_rowid();
    auto body = db_.cached(
        "INSERT INTO plan_bodies (plan_id, robot_groups, missions, assignment, failures, pddl)"
        " VALUES (?, ?, ?, ?, ?, ?)");
    body.bind(1, id).bind(2, codec::groups_to_json(plan.groups));
    body.bind(3, codec::strings_to_json(plan.missions)).bind(4, codec::strings_to_json(plan.assignment));
    body.bind(5, codec::failures_to_json(plan.failures)).bind(6, plan.pddl);
    body.run();
    return id;
  }

  // Caller holds mu_ and a write transaction: every other current plan is superseded by `id` (older ones;
  // a staged plan is no one's successor yet).
  void supersede_all_but(std::int64_t id) {
    auto supersede =
        db_.cached("UPDATE plans SET superseded_by = :id WHERE superseded_by IS NULL AND id < :id AND staged = 0");
    supersede.bind(":id", id).run();
  }

  enum class Level { leaf, coarse };
  // Caller holds mu_ and a write transaction: actions [from, to) of plan `id`, leaf (plan_actions) or coarse
  // (plan_coarse; seq is the position).
  void insert_action_rows(std::int64_t id, const std::vector<ActionRecord>& actions, std::size_t from, std::size_t to,
                          Level level = Level::leaf) {
    auto act = db_.cached(level == Level::leaf
                              ? "INSERT INTO plan_actions (plan_id, seq, robot, type, from_place, place, object,"
                                " start_ms, duration_ms, mission, state) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"
                              : "INSERT INTO plan_coarse (plan_id, seq, robot, type, from_place, place, object,"
                                " start_ms, duration_ms, mission, state) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    for (std::size_t i = from; i < to; ++i) {
      const auto& a = actions[i];
      with_context(
          [&] {
            return std::string(level == Level::leaf ? "save_plan: action " : "save_plan: coarse action ") +
                   std::to_string(i) + " (" + a.robot + " " + std::string(core::to_string(a.type)) + ")";
          },
          [&] {
            act.reset();
            act.bind(1, id).bind(2, i).bind(3, a.robot).bind(4, core::to_string(a.type));
            act.bind_text_or_null(5, a.from_place).bind_text_or_null(6, a.place);
            act.bind_text_or_null(7, a.object).bind(8, a.start_ms).bind(9, a.duration_ms);
            act.bind_text_or_null(10, a.mission).bind(11, a.state);
            act.run();
          });
    }
  }

  // Caller holds mu_ and a write transaction.
  void apply_status_updates(const std::vector<MissionStatusUpdate>& updates) {
    if (updates.empty()) return;
    const auto now = now_();
    auto st = db_.cached("UPDATE missions SET status = ?, reason = ?, updated_at = ? WHERE id = ?");
    for (const auto& u : updates) {
      st.reset();
      st.bind(1, u.status).bind(2, u.reason).bind(3, now).bind(4, u.id);
      if (run_in_context([&] { return "mission status update " + u.id; }, st) == 0)
        throw Error(0, "mission status update: no mission '" + u.id + "'");
    }
  }

  // Caller holds mu_ and a snapshot.
  std::optional<PlanRecord> read_plan(std::int64_t id) {
    auto st = db_.cached(
        "SELECT p.id, p.created_at, p.status, p.stats, b.robot_groups, b.missions, b.assignment, b.failures,"
        " b.pddl, p.superseded_by FROM plans p JOIN plan_bodies b ON b.plan_id = p.id"
        " WHERE p.id = ? AND p.staged = 0");
    st.bind(1, id);
    if (!st.step()) return std::nullopt;
    PlanRecord p;
    p.id = st.int64(0);
    p.created_at_ms = st.int64(1);
    p.status = read_plan_status(st.text(2));
    p.stats = codec::stats_from_json(st.text(3));
    p.groups = codec::groups_from_json(st.text(4));
    p.missions = codec::strings_from_json(st.text(5));
    p.assignment = codec::strings_from_json(st.text(6));
    p.failures = codec::failures_from_json(st.text(7));
    p.pddl = st.optional_text(8);
    p.superseded_by = st.optional_int64(9);

    for (auto level : {Level::coarse, Level::leaf}) {
      auto acts = db_.cached(level == Level::leaf
                                 ? "SELECT seq, robot, type, from_place, place, object, start_ms, duration_ms, mission,"
                                   " state FROM plan_actions WHERE plan_id = ? ORDER BY seq"
                                 : "SELECT seq, robot, type, from_place, place, object, start_ms, duration_ms, mission,"
                                   " state FROM plan_coarse WHERE plan_id = ? ORDER BY seq");
      acts.bind(1, id);
      auto& into = level == Level::leaf ? p.actions : p.coarse;
      while (acts.step()) {
        ActionRecord a;
        a.seq = acts.int64(0);
        a.robot = acts.text(1);
        const auto type = acts.text(2);
        auto t = action_type_from_string(type);
        if (!t) throw Error(0, "stored action has unknown type '" + type + "'");
        a.type = *t;
        a.from_place = acts.text(3);
        a.place = acts.text(4);
        a.object = acts.text(5);
        a.start_ms = acts.int64(6);
        a.duration_ms = acts.int64(7);
        a.mission = acts.text(8);
        a.state = acts.text(9);
        // a superseded plan's actions that never left the store were cancelled with it (nothing rewrote them)
        if (level == Level::leaf && p.superseded_by && a.state == "pending") a.state = "cancelled";
        into.push_back(std::move(a));
      }
    }
    return p;
  }

  // one connection, one user at a time (Database is not to be shared unguarded); recursive, because a batch
  // holds it from begin_batch() to commit_batch() while the calls in between take it again
  std::recursive_mutex mu_;
  int batch_depth_ = 0;
  std::atomic<int> batches_waiting_{0};         // batches waiting to take mu_ (stage_plan lets them go first)
  std::atomic<std::thread::id> batch_owner_{};  // the thread whose batch holds mu_, if any
  bool batch_open_ = false;                     // the batch's transaction has begun
  bool batch_doomed_ = false;                   // a nested unit rolled back: the outermost rolls back too
  Database db_;
  std::function<std::int64_t()> now_;
  DatabaseOptions database_options_;
  // the checkpoint thread (started by the first commit that wants one) and what it is told
  std::mutex checkpoint_mu_;
  std::condition_variable checkpoint_cv_;
  bool checkpoint_wanted_ = false, checkpoint_stop_ = false;
  int wal_frames_seen_ = 0, next_checkpoint_at_ = kCheckpointFrames;  // on_wal_commit's, under mu_
  std::thread checkpoint_thread_;
};

}  // namespace

std::unique_ptr<Store> open_sqlite_store(const std::string& path, StoreOptions options) {
  return std::make_unique<SqliteStore>(path, std::move(options));
}

std::unique_ptr<Store> open_store(const StoreConfig& config) {
  if (config.backend != "sqlite")
    throw StoreError(StoreError::Kind::other, "unknown storage backend '" + config.backend + "' (known: sqlite)");
  StoreOptions options;
  options.database.durability = config.power_loss ? Durability::power_loss : Durability::process_crash;
  return open_sqlite_store(config.path, std::move(options));
}

}  // namespace fleetd::storage
