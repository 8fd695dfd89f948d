// fleetsim's own safety check over the executed timeline, with no code shared with fleetd: a robot occupies
// the place it is in; moving from A to B it occupies B from the moment it starts and releases A when the
// move ends. Two robots in one place at one time is a violation. Not thread-safe (the caller locks).
// Robots fleetsim does not simulate (a real robot beside it) are *followed*: their moves come from fleetd's
// event stream, which may reach fleetsim a little after the action messages of the robots it simulates. So
// a move that meets a followed robot is judged when it ends: a violation only if the other robot is still
// there then (it did not leave during the whole move).
#pragma once

#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

namespace fleetsim {

class Occupancy {
 public:
  /// Where a robot is at the start (every robot of the world, simulated or not: parked ones block too).
  void place(const std::string& robot, const std::string& at);
  /// `robot` is not simulated: its moves are reported from fleetd's events (see above).
  void follow(const std::string& robot) { followed_.insert(robot); }
  [[nodiscard]] bool followed(const std::string& robot) const { return followed_.count(robot) != 0; }
  /// A move starts. Returns a violation text when `to` is held by another robot (the move is still recorded);
  /// `note` gets a consistency remark when the robot is not in `from`.
  std::optional<std::string> start_move(const std::string& robot, const std::string& from, const std::string& to,
                                        std::string* note = nullptr);
  /// The move ended: `from` is released. Returns the violation of a move that met a followed robot, if that
  /// robot is still in `to` (see above).
  std::optional<std::string> end_move(const std::string& robot, const std::string& from, const std::string& to);
  /// The move did not happen after all (a breakdown before arriving): `to` is released, the robot is in `from`.
  void abort_move(const std::string& robot, const std::string& from, const std::string& to);
  /// A robot acts at `at` (pick up, charge...): a remark when it is not there.
  [[nodiscard]] std::optional<std::string> check_at(const std::string& robot, const std::string& at) const;

  [[nodiscard]] std::set<std::string> held_by(const std::string& robot) const;
  [[nodiscard]] std::set<std::string> occupants(const std::string& place) const;
  [[nodiscard]] const std::vector<std::string>& violations() const { return violations_; }

 private:
  std::map<std::string, std::set<std::string>> occupants_;  // place -> robots
  std::map<std::string, std::set<std::string>> held_;       // robot -> places
  std::vector<std::string> violations_;
  std::set<std::string> followed_;
  struct Pending {
    std::string from, to;
    std::set<std::string> others;
  };
  std::map<std::string, Pending> pending_;  // moving robot -> the followed robots its move met
};

}  // namespace fleetsim
