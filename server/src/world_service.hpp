// The authoritative world: the WorldSpec fleetd serves, its element edits, blocks and their expiry, and the
// effects of completed actions (core::apply_effect, the rules re-planning uses too). Every change is written
// to the store in the current unit of work and announced through the event bus. Plain state on the kernel
// thread; the names snapshot that mission intake reads on the I/O threads is published under its own lock.
#pragma once

#include "events.hpp"

#include <fleetd/core/clock.hpp>
#include <fleetd/core/plan.hpp>
#include <fleetd/core/replan.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/core/world_element.hpp>
#include <fleetd/storage/store.hpp>

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

namespace fleetd::server {

class WorldService {
 public:
  WorldService(storage::Store& store, EventBus& bus, const core::Clock& clock)
      : store_(store), bus_(bus), clock_(clock) {}

  /// The world at start-up (as stored, or imported from `world_file` into an empty store).
  void load(core::WorldSpec spec);
  [[nodiscard]] const core::WorldSpec& spec() const { return spec_; }
  [[nodiscard]] const core::RobotSpec* robot(const std::string& name) const;
  [[nodiscard]] core::RobotSpec* robot(const std::string& name);
  /// A World with the current names (robots, places, objects): rebuilt only when names change. Any thread.
  [[nodiscard]] std::shared_ptr<const core::World> names() const;

  // ---- edits (refused while a plan executes: the caller checks). Throw core::DomainError.
  void replace(core::WorldSpec next);
  /// Throws DomainError not_found for an element the world does not have.
  [[nodiscard]] core::WorldElement element(core::ElementKind kind, const std::string& name) const;
  /// A world holding only the elements of `kind`.
  [[nodiscard]] core::WorldSpec elements(core::ElementKind kind) const;
  /// Returns the element as stored. conflict when one of that name exists, or the world it makes is invalid.
  core::WorldElement add(core::WorldElement e);
  /// Gets the element as it is and returns it changed (it may throw); its name cannot change.
  using Edit = std::function<core::WorldElement(const core::WorldElement&)>;
  core::WorldElement edit(core::ElementKind kind, const std::string& name, const Edit& change);
  /// conflict while something still refers to it.
  void remove(core::ElementKind kind, const std::string& name);

  // ---- blocks
  struct BlockResult {
    core::WorldElement element;
    std::optional<core::FailureReport> report;  // set for a block: what the plan in execution must avoid
  };
  /// An operator's block or unblock; a block with `expires_in_s` lifts by itself then.
  BlockResult set_blocked(core::ElementKind kind, const std::string& name, bool blocked,
                          std::optional<double> expires_in_s);
  /// A robot's report of a blocked connection (from, to) or place; returns the expiry in ms if it has one.
  std::optional<core::Millis> block_reported(const std::string& from, const std::string& to, const std::string& place,
                                             std::optional<double> expires_in_s, const std::string& why);
  /// Lifts the blocks whose time has come; true if any lifted (the next round may use them again).
  bool lift_expired();
  /// When the next block lifts, if one has an expiry.
  [[nodiscard]] std::optional<core::Clock::SteadyTime> next_expiry() const;

  // ---- execution
  /// The effect of a completed action on robots and objects (stored; a move is announced as a position).
  void apply_completion(const core::World& w, const core::Action& a);
  void set_robot_status(const std::string& name, core::RobotStatus status, const std::string& place = {});
  /// The world changes a re-plan decided (blocks, broken and lost robots, objects left behind). A place
  /// blocked because a robot was lost while entering it (a block_place naming the robot) is held for it.
  void apply_changes(const std::vector<core::WorldChange>& changes);
  /// The robot says where it is again (its hello names a place): the place held for it is unblocked (an
  /// event says so). False when none was held. In memory, like expiries: after a restart the block stays.
  bool release_lost_hold(const std::string& robot);

 private:
  std::map<std::string, std::string> lost_holds_;  // robot -> the place blocked while it may be there
  /// set_blocked, with the event's reason after "place X unblocked" (" by an operator" for set_blocked).
  BlockResult set_blocked(core::ElementKind kind, const std::string& name, bool blocked,
                          std::optional<double> expires_in_s, const std::string& why);
  /// Index of the element in its array; throws not_found.
  [[nodiscard]] std::size_t index_of(core::ElementKind kind, const std::string& name) const;
  struct BlockKey {
    std::string place, from, to;  // place set, or from and to (in the world's order)
    auto operator<=>(const BlockKey&) const = default;
  };
  void save(core::WorldSpec next);
  core::ConnectionSpec* find_connection(const std::string& a, const std::string& b);
  std::optional<core::Millis> set_expiry(const BlockKey& key, std::optional<double> expires_in_s);
  void names_changed();

  storage::Store& store_;
  EventBus& bus_;
  const core::Clock& clock_;
  core::WorldSpec spec_;
  // robot name -> index in spec_.robots: a robot's frame looks its robot up; rebuilt with the names
  std::unordered_map<std::string, std::size_t> robot_index_;
  // Kept in memory only: after a restart such a block stays until someone unblocks it (the safe side).
  std::map<BlockKey, core::Clock::SteadyTime> expiry_;
  mutable std::mutex names_mu_;
  std::shared_ptr<const core::World> names_;
};

}  // namespace fleetd::server
