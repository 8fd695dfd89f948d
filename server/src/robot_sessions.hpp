// Robot sessions: which connection speaks for each robot, when it was last heard of, whether an operator
// paused it, whether it is lost. Plain state on the kernel thread; time from the injected clock, frames
// through the outbox (sent once the unit of work that decided them has committed).
#pragma once

#include "events.hpp"

#include <fleetd/api/websocket.hpp>
#include <fleetd/core/clock.hpp>
#include <fleetd/core/world.hpp>

#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace fleetd::server {

struct RobotLive {
  std::shared_ptr<api::WsConnection> conn;  // the session that said hello; null when disconnected
  bool paused = false;
  bool lost = false;
  bool ever_connected = false;  // since fleetd started
  core::Clock::SteadyTime last_seen{};
  std::optional<core::Position> position;
  std::string reported_place;  // the place the robot last said it is in (hello, heartbeat); "" if none
};

class RobotSessions {
 public:
  /// How long a robot that has not connected since fleetd started has before it counts as lost (when it has
  /// work): at least this, or the heartbeat timeout if that is longer.
  static constexpr std::chrono::milliseconds kFirstConnectGrace{10'000};

  RobotSessions(const core::Clock& clock, std::chrono::milliseconds heartbeat_timeout, Outbox& outbox)
      : clock_(clock), timeout_(heartbeat_timeout), outbox_(outbox) {}

  /// One entry per robot of the world (paused as stored); entries of robots that are gone are dropped.
  void sync(const core::WorldSpec& spec);
  /// (Its `conn` is changed by attach and detach only: they keep the count of connected robots.)
  [[nodiscard]] RobotLive& at(const std::string& name) { return live_[name]; }
  [[nodiscard]] const RobotLive* find(const std::string& name) const;
  /// Connected, not paused, not lost: may be given actions.
  [[nodiscard]] bool ready(const std::string& name) const;
  [[nodiscard]] bool active(const std::string& name, const std::shared_ptr<api::WsConnection>& conn) const;

  /// Makes `conn` the robot's session (after its hello); the session it replaces is closed (1008).
  void attach(const std::string& name, std::shared_ptr<api::WsConnection> conn);
  /// The session closed; returns false when it was not the robot's session (an old, replaced one).
  bool detach(const std::string& name, const std::shared_ptr<api::WsConnection>& conn);
  /// Heard from: resets the heartbeat deadline. Returns true when the robot was lost (it is back).
  bool seen(const std::string& name);

  /// Queues a frame for the robot's session, if it has one.
  void send(const std::string& name, std::string text);

  /// Robots whose heartbeat is overdue now and that count as lost: an open session gone silent, or an
  /// offline robot that `has_work` (one that never connected: after kFirstConnectGrace at least). They are
  /// marked lost and returned.
  std::vector<std::string> overdue(const std::function<bool(const std::string&)>& has_work);
  /// When the next robot could become overdue (for the kernel's timer).
  [[nodiscard]] core::Clock::SteadyTime next_deadline() const;

  [[nodiscard]] std::size_t connected() const;
  [[nodiscard]] std::chrono::milliseconds timeout() const { return timeout_; }
  void close_all(std::uint16_t code, const std::string& reason);
  [[nodiscard]] const std::map<std::string, RobotLive>& all() const { return live_; }

 private:
  const core::Clock& clock_;
  std::chrono::milliseconds timeout_;
  Outbox& outbox_;
  std::map<std::string, RobotLive> live_;
  std::size_t connected_ = 0;  // entries with a session: the gauge asks after every unit of work
};

}  // namespace fleetd::server
