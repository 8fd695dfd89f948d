// The fleet service: the state fleetd serves and the loops that move it. It owns the world (a WorldSpec,
// rebuilt into a core::World per planning round), the queued missions, the planning loop (rounds on the
// worker pool, every plan validated before it is stored), the dispatcher over the current plan, the robot
// sessions and the operator event stream. Every change is written to the Store before it is announced.
//
// One plan is dispatched at a time. A robot's failure is re-planned by core::ReplanPolicy from the current
// state: a blocked path re-plans only the reporter's group (other groups keep their remaining actions), and
// an operator's block only the groups whose routes use it; a breakdown or a lost robot re-plans the fleet
// without it; reports arriving together make one re-plan, and the merged plan replaces the current one
// without disturbing actions that are released or running (docs/replanning.md, "In fleetd"). New missions,
// a cancellation, or a failure with
// another reason re-plan the whole fleet by draining: unstarted actions are cancelled, started ones finish,
// then the unfinished missions are queued again and planned in one round with the new ones.
#pragma once

#include <fleetd/api/http.hpp>
#include <fleetd/api/metrics.hpp>
#include <fleetd/api/websocket.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/server/config.hpp>
#include <fleetd/storage/store.hpp>

#include <nlohmann/json.hpp>

#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace fleetd::server {

class WorkerPool;

class Fleet {
 public:
  Fleet(const Config& config, storage::Store& store, WorkerPool& pool, api::Metrics& metrics);
  ~Fleet();
  Fleet(const Fleet&) = delete;
  Fleet& operator=(const Fleet&) = delete;

  /// Loads the world (importing config.world_file into an empty store), requeues interrupted missions,
  /// resumes the current plan, and starts the planning and heartbeat loops. Throws on a bad world file.
  void start();
  /// Stops the loops (a round in progress is finished and stored, or its missions requeued), tells the
  /// robots' sessions to close and forgets them. Idempotent.
  void stop();

  // ---- world (REST). Throw api::ApiError (400 bad element, 404 unknown, 409 conflicts).
  [[nodiscard]] nlohmann::json world_json() const;
  void replace_world(core::WorldSpec spec);
  [[nodiscard]] nlohmann::json element_json(const std::string& kind, const std::string& name) const;
  [[nodiscard]] nlohmann::json elements_json(const std::string& kind) const;
  /// kind: places | robots | objects | connections; name for connections is "from/to".
  nlohmann::json add_element(const std::string& kind, const nlohmann::json& body);
  nlohmann::json patch_element(const std::string& kind, const std::string& name, const nlohmann::json& patch);
  void remove_element(const std::string& kind, const std::string& name);
  /// Blocks or unblocks a place or connection; a block with `expires_in_s` lifts by itself then.
  nlohmann::json set_blocked(const std::string& kind, const std::string& name, bool blocked,
                             std::optional<double> expires_in_s = std::nullopt);

  // ---- missions
  /// Called once per submission with the stored records (ids, status queued), or with the error that
  /// refused it (storage failed; nothing of it is stored).
  using SubmitDone = std::function<void(std::vector<storage::MissionRecord>, std::exception_ptr)>;
  /// Validates now (throws api::ApiError 400/409/503 before queueing anything), then hands the submission to
  /// the group commit: `done` is called once it is durable in the store. With `later` (api::Request::later),
  /// the commit runs there, shared with the submissions that arrive before it runs; without, at once.
  void submit_async(nlohmann::json body, SubmitDone done,
                    const std::function<void(std::function<void()>)>& later = {});
  /// The same, waiting for the commit. Returns the stored records.
  std::vector<storage::MissionRecord> submit(const nlohmann::json& body);
  [[nodiscard]] nlohmann::json mission_json(const storage::MissionRecord& m) const;
  /// mission_json(m).dump(), without building the value (the 201 of every submission carries it).
  [[nodiscard]] std::string mission_text(const storage::MissionRecord& m) const;
  [[nodiscard]] storage::MissionRecord mission(const std::string& id) const;
  [[nodiscard]] storage::MissionPage missions(const storage::MissionFilter& f, std::int64_t limit, std::int64_t offset) const;
  storage::MissionRecord cancel(const std::string& id);

  // ---- plans
  [[nodiscard]] storage::PlanRecord plan(std::optional<std::int64_t> id) const;  // none = current
  [[nodiscard]] storage::PlanPage plans(std::int64_t limit, std::int64_t offset) const;
  [[nodiscard]] std::string plan_text(const storage::PlanRecord& record) const;
  /// An operator's fleet re-plan (core::ReplanPolicy, scope fleet) of the plan in execution; coalesced with
  /// failure reports that arrive at the same time. Without an executing plan, nothing to re-plan.
  nlohmann::json request_replan();

  // ---- robots (runtime)
  [[nodiscard]] nlohmann::json robots_json() const;
  [[nodiscard]] nlohmann::json robot_json(const std::string& name) const;
  nlohmann::json pause_robot(const std::string& name, bool paused);
  nlohmann::json pause_fleet(bool paused);

  // ---- sessions
  [[nodiscard]] std::optional<api::Response> check_robot(const std::string& name) const;
  api::WsHandlers open_robot(const std::string& name, std::shared_ptr<api::WsConnection> conn);
  /// kinds: the event kinds wanted (empty = all). Throws ApiError 400 on an unknown kind.
  api::WsHandlers open_operator(std::set<std::string> kinds, std::shared_ptr<api::WsConnection> conn);
  [[nodiscard]] static const std::vector<std::string>& event_kinds();
  [[nodiscard]] static std::set<std::string> parse_kinds(const std::string& csv);

  // ---- health and test support
  [[nodiscard]] nlohmann::json health() const;
  /// No round running or wanted, and nothing released or started: what tests wait for.
  [[nodiscard]] bool quiescent() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace fleetd::server
