#include "robot_sessions.hpp"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <set>
#include <string_view>

namespace fleetd::server {

void RobotSessions::sync(const core::WorldSpec& spec) {
  for (const auto& r : spec.robots) {
    auto [it, added] = live_.try_emplace(r.name);
    if (added) {
      it->second.paused = r.status == core::RobotStatus::paused;
      it->second.last_seen = clock_.steady_now();
    }
  }
  std::set<std::string_view> known;
  for (const auto& r : spec.robots) known.insert(r.name);
  for (auto it = live_.begin(); it != live_.end();) {
    if (known.count(it->first)) {
      ++it;
      continue;
    }
    if (it->second.conn) --connected_;
    it = live_.erase(it);
  }
}

const RobotLive* RobotSessions::find(const std::string& name) const {
  auto it = live_.find(name);
  return it == live_.end() ? nullptr : &it->second;
}

bool RobotSessions::ready(const std::string& name) const {
  const auto* r = find(name);
  return r && r->conn && !r->paused && !r->lost;
}

bool RobotSessions::active(const std::string& name, const std::shared_ptr<api::WsConnection>& conn) const {
  const auto* r = find(name);
  return r && r->conn && r->conn == conn;
}

void RobotSessions::attach(const std::string& name, std::shared_ptr<api::WsConnection> conn) {
  auto& r = live_[name];
  if (r.conn && r.conn != conn) {
    spdlog::warn("robot {}: a second session from {} replaces the one from {}", name, conn->remote(), r.conn->remote());
    r.conn->close(1008, "replaced by a new connection");
  }
  if (!r.conn && conn) ++connected_;
  r.conn = std::move(conn);
  r.ever_connected = true;
  r.last_seen = clock_.steady_now();
}

bool RobotSessions::detach(const std::string& name, const std::shared_ptr<api::WsConnection>& conn) {
  auto it = live_.find(name);
  if (it == live_.end() || it->second.conn != conn) return false;
  if (it->second.conn) --connected_;
  it->second.conn.reset();
  it->second.last_seen = clock_.steady_now();
  return true;
}

bool RobotSessions::seen(const std::string& name) {
  auto& r = live_[name];
  r.last_seen = clock_.steady_now();
  return std::exchange(r.lost, false);
}

void RobotSessions::send(const std::string& name, std::string text) {
  auto it = live_.find(name);
  if (it != live_.end() && it->second.conn) outbox_.send(it->second.conn, std::move(text));
}

std::vector<std::string> RobotSessions::overdue(const std::function<bool(const std::string&)>& has_work) {
  std::vector<std::string> out;
  const auto now = clock_.steady_now();
  for (auto& [name, r] : live_) {
    // a robot that has not connected since fleetd started gets longer to do so (it may be starting too)
    const auto allowed = r.ever_connected ? timeout_ : std::max(timeout_, kFirstConnectGrace);
    if (r.lost || now - r.last_seen < allowed) continue;
    // lost: silent on an open session, or away with work to do; merely offline with nothing to do is not
    if (!r.conn && !has_work(name)) continue;
    r.lost = true;
    out.push_back(name);
  }
  return out;
}

core::Clock::SteadyTime RobotSessions::next_deadline() const {
  const auto now = clock_.steady_now();
  auto next = now + timeout_;
  for (const auto& [name, r] : live_) {
    if (r.lost) continue;
    const auto allowed = r.ever_connected ? timeout_ : std::max(timeout_, kFirstConnectGrace);
    // past it and not lost: offline with nothing to do (overdue() passed it over). Looked at again a timeout
    // from now (it may have been given work meanwhile), not at once: a deadline in the past would fire the
    // timer again at once, for ever, and spin the kernel while such a robot is away
    if (const auto at = r.last_seen + allowed; at > now) next = std::min(next, at);
  }
  return next;
}

std::size_t RobotSessions::connected() const { return connected_; }

void RobotSessions::close_all(std::uint16_t code, const std::string& reason) {
  for (auto& [name, r] : live_)
    if (r.conn) {
      r.conn->close(code, reason);
      r.conn.reset();
    }
  connected_ = 0;
}

}  // namespace fleetd::server
