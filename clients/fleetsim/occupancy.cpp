#include "occupancy.hpp"

namespace fleetsim {

namespace {
std::string join(const std::set<std::string>& s) {
  std::string out;
  for (const auto& x : s) out += (out.empty() ? "" : ",") + x;
  return out.empty() ? "nowhere" : out;
}
}  // namespace

void Occupancy::place(const std::string& robot, const std::string& at) {
  for (const auto& p : held_[robot]) occupants_[p].erase(robot);
  held_[robot] = {at};
  occupants_[at].insert(robot);
}

std::optional<std::string> Occupancy::start_move(const std::string& robot, const std::string& from,
                                                 const std::string& to, std::string* note) {
  auto& held = held_[robot];
  if (note && !held.count(from)) *note = robot + " starts a move from " + from + " but was in " + join(held);
  std::optional<std::string> violation;
  std::set<std::string> others, later;
  for (const auto& r : occupants_[to]) {
    if (r == robot) continue;
    // a followed robot on either side: judged at the end of the move (its events may lag)
    if (followed(r) || followed(robot))
      later.insert(r);
    else
      others.insert(r);
  }
  if (!others.empty()) {
    violation = robot + " moves into " + to + " (from " + from + ") while " + join(others) + " is there";
    violations_.push_back(*violation);
  }
  if (!later.empty()) pending_[robot] = {from, to, later};
  held.insert(to);
  occupants_[to].insert(robot);
  return violation;
}

std::optional<std::string> Occupancy::end_move(const std::string& robot, const std::string& from,
                                               const std::string& to) {
  std::optional<std::string> violation;
  if (auto it = pending_.find(robot); it != pending_.end()) {
    std::set<std::string> still;
    for (const auto& r : it->second.others)
      if (occupants_[to].count(r)) still.insert(r);
    if (it->second.to == to && !still.empty()) {
      violation = robot + " moves into " + to + " (from " + it->second.from + ") while " + join(still) +
                  " is there (and stays for the whole move)";
      violations_.push_back(*violation);
    }
    pending_.erase(it);
  }
  if (from == to) return violation;
  held_[robot].erase(from);
  occupants_[from].erase(robot);
  // a robot that had strayed (see start_move's note) is now only where it arrived
  for (auto it = held_[robot].begin(); it != held_[robot].end();) {
    if (*it != to) {
      occupants_[*it].erase(robot);
      it = held_[robot].erase(it);
    } else {
      ++it;
    }
  }
  return violation;
}

void Occupancy::abort_move(const std::string& robot, const std::string& from, const std::string& to) {
  pending_.erase(robot);
  if (from == to) return;
  held_[robot].erase(to);
  occupants_[to].erase(robot);
  held_[robot].insert(from);
  occupants_[from].insert(robot);
}

std::optional<std::string> Occupancy::check_at(const std::string& robot, const std::string& at) const {
  auto it = held_.find(robot);
  if (it != held_.end() && it->second.count(at)) return std::nullopt;
  return robot + " acts at " + at + " but is in " + (it == held_.end() ? std::string("nowhere") : join(it->second));
}

std::set<std::string> Occupancy::held_by(const std::string& robot) const {
  auto it = held_.find(robot);
  return it == held_.end() ? std::set<std::string>{} : it->second;
}

std::set<std::string> Occupancy::occupants(const std::string& place) const {
  auto it = occupants_.find(place);
  return it == occupants_.end() ? std::set<std::string>{} : it->second;
}

}  // namespace fleetsim
