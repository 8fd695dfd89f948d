#include <fleetd/server/dispatcher.hpp>

#include <algorithm>
#include <map>
#include <numeric>

namespace fleetd::server {

using core::Action;

DependencyGraph build_dependency_graph(const std::vector<Action>& actions) {
  const auto n = actions.size();
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return actions[a].start < actions[b].start; });

  DependencyGraph g;
  g.deps.assign(n, {});
  g.dependents.assign(n, {});
  // walking in (start, index) order, remember per robot its last action, per place the moves out of it,
  // per object each robot's last use
  std::map<std::uint32_t, std::size_t> last_of_robot;
  std::map<std::uint32_t, std::vector<std::size_t>> moves_out_of;             // place -> actions leaving it
  std::map<std::uint32_t, std::map<std::uint32_t, std::size_t>> last_use_of;  // object -> robot -> action
  for (auto i : order) {
    const auto& a = actions[i];
    auto& deps = g.deps[i];
    if (auto it = last_of_robot.find(a.robot.v); it != last_of_robot.end()) deps.push_back(it->second);
    if (core::is_move(a.type) && a.place.valid()) {
      if (auto it = moves_out_of.find(a.place.v); it != moves_out_of.end())
        for (auto j : it->second)
          if (actions[j].robot != a.robot) deps.push_back(j);
    }
    if (a.object.valid()) {
      if (auto it = last_use_of.find(a.object.v); it != last_use_of.end())
        for (const auto& [robot, j] : it->second)
          if (robot != a.robot.v) deps.push_back(j);
    }
    std::sort(deps.begin(), deps.end());
    deps.erase(std::unique(deps.begin(), deps.end()), deps.end());
    for (auto d : deps) g.dependents[d].push_back(i);

    last_of_robot[a.robot.v] = i;
    if (core::is_move(a.type) && a.from.valid()) moves_out_of[a.from.v].push_back(i);
    if (a.object.valid()) last_use_of[a.object.v][a.robot.v] = i;
  }
  return g;
}

std::string_view to_string(ActionState s) {
  switch (s) {
    case ActionState::pending: return "pending";
    case ActionState::released: return "released";
    case ActionState::started: return "started";
    case ActionState::completed: return "completed";
    case ActionState::failed: return "failed";
    case ActionState::cancelled: return "cancelled";
  }
  return "pending";
}

std::optional<ActionState> action_state_from_string(std::string_view s) {
  for (auto st : {ActionState::pending, ActionState::released, ActionState::started, ActionState::completed,
                  ActionState::failed, ActionState::cancelled})
    if (to_string(st) == s) return st;
  return std::nullopt;
}

void Dispatcher::load(std::vector<Action> actions, std::vector<ActionState> states, std::size_t robot_count) {
  actions_ = std::move(actions);
  graph_ = build_dependency_graph(actions_);
  states_ = states.size() == actions_.size() ? std::move(states)
                                             : std::vector<ActionState>(actions_.size(), ActionState::pending);
  ready_.resize(std::max(ready_.size(), robot_count), 0);
  waiting_.assign(actions_.size(), 0);
  open_ = 0;
  by_robot_.assign(std::max(ready_.size(), robot_count), {});
  candidates_.clear();
  std::vector<std::size_t> order(actions_.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](auto a, auto b) { return actions_[a].start < actions_[b].start; });
  for (auto i : order) {
    const auto r = actions_[i].robot.v;
    if (r >= by_robot_.size()) by_robot_.resize(r + 1);
    by_robot_[r].push_back(i);
  }
  for (std::size_t i = 0; i < actions_.size(); ++i) {
    if (!is_final(states_[i])) ++open_;
    for (auto d : graph_.deps[i])
      if (states_[d] != ActionState::completed) ++waiting_[i];
    if (states_[i] == ActionState::pending && waiting_[i] == 0) candidates_.push_back(i);
  }
}

void Dispatcher::restore(std::size_t i, ActionState s) {
  if (i >= actions_.size() || states_[i] == s) return;
  const auto from = states_[i];
  if (!is_final(from) && is_final(s)) --open_;
  if (is_final(from) && !is_final(s)) ++open_;
  states_[i] = s;
  if (s == ActionState::completed && from != ActionState::completed)
    for (auto d : graph_.dependents[i])
      if (waiting_[d] > 0 && --waiting_[d] == 0 && states_[d] == ActionState::pending) candidates_.push_back(d);
  if (s == ActionState::pending && waiting_[i] == 0) candidates_.push_back(i);
}

void Dispatcher::set_ready(core::RobotId r, bool ready) {
  if (r.v >= ready_.size()) ready_.resize(r.v + 1, 0);
  ready_[r.v] = ready ? 1 : 0;
}

bool Dispatcher::releasable() const {
  if (halted_) return false;
  return std::any_of(candidates_.begin(), candidates_.end(), [&](auto i) {
    return states_[i] == ActionState::pending && waiting_[i] == 0 && ready(actions_[i].robot);
  });
}

std::vector<std::size_t> Dispatcher::release(std::size_t limit) {
  std::vector<std::size_t> out;
  if (halted_) return out;
  // candidates stay while their robot is not ready (or the limit is reached); released, cancelled or stale
  // ones leave the list
  std::vector<std::size_t> keep;
  for (auto i : candidates_) {
    if (states_[i] != ActionState::pending || waiting_[i] != 0) continue;
    if (!ready(actions_[i].robot) || out.size() >= limit) {
      keep.push_back(i);
      continue;
    }
    states_[i] = ActionState::released;
    out.push_back(i);
  }
  std::sort(keep.begin(), keep.end());
  keep.erase(std::unique(keep.begin(), keep.end()), keep.end());
  candidates_ = std::move(keep);
  std::sort(out.begin(), out.end());  // in plan order, as before
  return out;
}

Dispatcher::Refusal Dispatcher::report(core::RobotId r, std::size_t i, ActionState to) {
  if (i >= actions_.size()) return Refusal::unknown_action;
  if (actions_[i].robot != r) return Refusal::not_yours;
  auto from = states_[i];
  // completed only after started (a robot cannot finish what it never began); failed also before it starts
  bool ok = (to == ActionState::started && from == ActionState::released) ||
            (to == ActionState::completed && (from == ActionState::started || from == ActionState::cancelled)) ||
            (to == ActionState::failed &&
             (from == ActionState::released || from == ActionState::started ||
              // a robot told to cancel may already be under way: its report of the end still counts
              from == ActionState::cancelled));
  if (!ok) return Refusal::out_of_order;
  states_[i] = to;
  if (!is_final(from) && is_final(to)) --open_;
  if (to == ActionState::completed)
    for (auto d : graph_.dependents[i])
      if (waiting_[d] > 0 && --waiting_[d] == 0 && states_[d] == ActionState::pending) candidates_.push_back(d);
  return Refusal::none;
}

Dispatcher::Refusal Dispatcher::started(core::RobotId r, std::size_t i) { return report(r, i, ActionState::started); }
Dispatcher::Refusal Dispatcher::completed(core::RobotId r, std::size_t i) {
  return report(r, i, ActionState::completed);
}
Dispatcher::Refusal Dispatcher::failed(core::RobotId r, std::size_t i) { return report(r, i, ActionState::failed); }

std::vector<std::size_t> Dispatcher::cancel_unstarted() {
  std::vector<std::size_t> told;
  for (std::size_t i = 0; i < actions_.size(); ++i) {
    if (states_[i] == ActionState::released) told.push_back(i);
    if (states_[i] == ActionState::pending || states_[i] == ActionState::released) {
      states_[i] = ActionState::cancelled;
      --open_;
    }
  }
  return told;
}

const std::vector<std::size_t>& Dispatcher::of_robot(core::RobotId r) const {
  static const std::vector<std::size_t> none;
  return r.v < by_robot_.size() ? by_robot_[r.v] : none;
}

bool Dispatcher::has_open(core::RobotId r) const {
  const auto& list = of_robot(r);
  return std::any_of(list.begin(), list.end(), [&](auto i) { return !is_final(states_[i]); });
}

std::vector<std::size_t> Dispatcher::in_flight(core::RobotId r) const {
  std::vector<std::size_t> out;
  for (auto i : of_robot(r))
    if (states_[i] == ActionState::released || states_[i] == ActionState::started) out.push_back(i);
  std::sort(out.begin(), out.end());
  return out;
}

std::optional<std::size_t> Dispatcher::current(core::RobotId r) const {
  auto f = in_flight(r);
  if (f.empty()) return std::nullopt;
  return f.front();
}

}  // namespace fleetd::server
