// The storage interface the server codes against. SQLite (sqlite_store.hpp) is the embedded default; a
// PostgreSQL backend for sites running several fleetd instances implements the same class without any change
// to core or to callers (docs/storage.md, "Adding a backend").
//
// Contract shared by every backend:
// - Each method is atomic: it either applies completely or throws and changes nothing.
// - Invalid input (a duplicate id, a reference to an unknown place, a status outside kMissionStatuses) throws
//   an exception whose type the backend documents (SqliteStore: storage::Error with is_constraint()).
// - Targeted updates return false when the row they name does not exist, and change nothing then.
// - Listings take `limit` (< 0: no limit) and `offset` (< 0 is treated as 0) and report the total count.
// - The store does not validate worlds against the planning rules (that is core::World's job, done by the
//   caller before saving); its own constraints are the last line of defence, not the first.
#pragma once

#include <fleetd/core/world.hpp>
#include <fleetd/storage/error.hpp>
#include <fleetd/storage/records.hpp>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace fleetd::storage {

/// Thread-safety: every implementation may be called from several threads at once.
class Store {
 public:
  Store() = default;
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;
  virtual ~Store() = default;

  // ---- world
  /// Replaces the stored world with `world` in one transaction: on failure the previous world stays intact.
  virtual void save_world(const core::WorldSpec& world) = 0;
  /// The stored world exactly as saved (order of every list, doubles bit for bit), or none if never saved.
  [[nodiscard]] virtual std::optional<core::WorldSpec> load_world() = 0;
  virtual bool set_robot_state(std::string_view robot, std::string_view place, core::RobotStatus status) = 0;
  /// Matches the connection in either direction (connections are traversable both ways).
  virtual bool set_connection_blocked(std::string_view from, std::string_view to, bool blocked) = 0;
  virtual bool set_place_blocked(std::string_view place, bool blocked) = 0;
  /// Exactly one of `place` (lying there) and `used_by` (a robot holds it) is non-empty.
  virtual bool set_object_location(std::string_view object, std::string_view place, std::string_view used_by) = 0;

  // ---- missions
  /// All or nothing, in one transaction. When it returns, the missions are durable (see Durability).
  void insert_missions(const std::vector<MissionRecord>& missions) { (void)insert_missions(missions, {}); }
  /// The same, with events appended in the same transaction (a submission and its announcement are one
  /// fact: both are stored or neither). Returns the events' seqs, in order.
  virtual std::vector<std::int64_t> insert_missions(const std::vector<MissionRecord>& missions,
                                                    const std::vector<NewEvent>& events) = 0;
  /// Sets status, reason and updated_at (the store's clock). No transition rules are enforced here.
  virtual bool update_mission_status(std::string_view id, std::string_view status, std::string_view reason) = 0;
  /// Several status changes, all or nothing: an unknown id or a bad status throws and changes none.
  virtual void update_mission_statuses(const std::vector<MissionStatusUpdate>& updates) = 0;
  [[nodiscard]] virtual std::optional<MissionRecord> get_mission(std::string_view id) = 0;
  /// For each id, whether a stored mission has it (the intake's duplicate check of a batch: one lock, no
  /// records decoded).
  [[nodiscard]] virtual std::vector<bool> missions_exist(const std::vector<std::string>& ids) {
    std::vector<bool> out;
    out.reserve(ids.size());
    for (const auto& id : ids) out.push_back(get_mission(id).has_value());
    return out;
  }
  [[nodiscard]] virtual MissionPage list_missions(const MissionFilter& filter, std::int64_t limit,
                                                  std::int64_t offset) = 0;
  /// Every mission in one of `statuses`, in the order they were stored (e.g. the queued and planning ones at start-up).
  [[nodiscard]] virtual std::vector<MissionRecord> missions_with_status(const std::vector<std::string>& statuses) = 0;

  // ---- plans
  /// Stores the plan and its actions, marks the previous current plan superseded by it, and applies
  /// `mission_updates` (typically: the planned missions -> "planned", the failed ones -> "failed" with the
  /// reason), all in one transaction, so a crash never leaves a plan whose missions still look unplanned.
  /// An update naming an unknown mission throws and nothing is stored. Sets created_at from the store's clock
  /// if the record's is 0. Returns the new id.
  virtual std::int64_t save_plan(const PlanRecord& plan, const std::vector<MissionStatusUpdate>& mission_updates) = 0;
  std::int64_t save_plan(const PlanRecord& plan) { return save_plan(plan, {}); }
  /// Writes a plan that is not yet in effect: a re-plan's result, written while the plan it replaces still
  /// runs. Its action rows go in several short transactions of their own, outside any batch (call it from a
  /// thread that holds none), so that another thread's batch waits for one of them at most. A staged plan is
  /// not current, listed or read until activate_plan; a restart discards it (discard_staged_plans). Returns its id.
  virtual std::int64_t stage_plan(const PlanRecord& plan) = 0;
  /// Makes staged plan `id` the current one: it supersedes the current plan, its created_at becomes
  /// `created_at_ms` (0: the store's clock). Joins the caller's batch. Throws if `id` is not a staged plan.
  virtual void activate_plan(std::int64_t id, std::int64_t created_at_ms) = 0;
  /// Deletes staged plan `id` and its actions (its re-plan was not taken). Returns false if there is none.
  virtual bool discard_staged_plan(std::int64_t id) = 0;
  /// Deletes every staged plan (at start-up: what a stopped fleetd was staging); returns how many.
  virtual std::int64_t discard_staged_plans() = 0;
  /// The newest plan that nothing supersedes.
  [[nodiscard]] virtual std::optional<PlanRecord> current_plan() = 0;
  [[nodiscard]] virtual std::optional<PlanRecord> get_plan(std::int64_t id) = 0;
  [[nodiscard]] virtual PlanPage list_plans(std::int64_t limit, std::int64_t offset) = 0;
  /// The execution state of leaf action `seq` of plan `plan_id`.
  virtual bool update_action_state(std::int64_t plan_id, std::int64_t seq, std::string_view state) = 0;
  /// Every action of plan `plan_id` still pending becomes cancelled (the plan is drained); returns how many.
  /// A superseded plan's actions that are still pending read as cancelled without it (get_plan).
  virtual std::int64_t cancel_pending_actions(std::int64_t plan_id) = 0;

  // ---- events
  /// Appends to the log (payload must be JSON); returns its seq, greater than every earlier one.
  virtual std::int64_t append_event(std::string_view kind, std::string_view json_payload) = 0;
  /// Events with seq > `after`, in seq order, at most `limit`.
  [[nodiscard]] virtual std::vector<EventRecord> events_since(std::int64_t after, std::int64_t limit) = 0;

  // ---- units of work
  /// From begin_batch() to the matching commit_batch() or rollback_batch(), the calls this thread makes share
  /// one transaction: one commit (one WAL write, one fsync under power_loss) instead of one per call. Each
  /// call stays atomic on its own (a call that throws changes nothing, the others keep their changes), but
  /// none is durable before commit_batch() returns. Other threads' calls wait until then. Batches nest: only
  /// the outermost commits; a nested rollback dooms the outermost, whose commit then rolls back and throws.
  /// Prefer the UnitOfWork guard below.
  virtual void begin_batch() = 0;
  /// Commits the batch (the outermost one) and ends it; if the commit fails, the batch's changes are rolled
  /// back, the batch ends, and the error is thrown.
  virtual void commit_batch() = 0;
  /// Ends the batch without keeping anything of it (the outermost rolls back; a nested one dooms it).
  virtual void rollback_batch() = 0;

  class UnitOfWork;
};

/// Scope guard for a unit of work (after SQLiteCpp's Transaction): begins a batch, and rolls it back when
/// the scope ends unless commit() was called. A commit failure is thrown by commit(), never swallowed.
class Store::UnitOfWork {
 public:
  explicit UnitOfWork(Store& s) : store_(&s) { s.begin_batch(); }
  UnitOfWork(const UnitOfWork&) = delete;
  UnitOfWork& operator=(const UnitOfWork&) = delete;
  ~UnitOfWork() {
    if (store_ == nullptr) return;
    try {
      store_->rollback_batch();
    } catch (...) {  // NOLINT(bugprone-empty-catch): a rollback that fails leaves nothing committed either
    }
  }
  /// Durable when it returns (for the outermost unit); throws what commit_batch() throws.
  void commit() { std::exchange(store_, nullptr)->commit_batch(); }
  /// Ends it now without keeping anything.
  void rollback() { std::exchange(store_, nullptr)->rollback_batch(); }

 private:
  Store* store_;
};

/// Where and how to store: the backend by name and its options. The daemon calls open_store() and knows
/// nothing else of the backend.
struct StoreConfig {
  std::string backend = "sqlite";  // the only one today
  std::string path;                // sqlite: the database file, or ":memory:"
  bool power_loss = false;         // fsync every commit (sqlite: synchronous=FULL) rather than process_crash
};

/// Opens the configured backend. Throws StoreError for an unknown backend or a store that cannot be opened.
[[nodiscard]] std::unique_ptr<Store> open_store(const StoreConfig& config);

}  // namespace fleetd::storage
