// Robot sessions on the kernel: hello and welcome, heartbeats and loss, action reports and failures, the
// robots' views (REST and the operators' snapshot), pausing robots and the fleet.
#include "kernel.hpp"

#include <fleetd/server/logging.hpp>

#include <fleetd/core/error.hpp>
#include <fleetd/server/report_checks.hpp>

#include <spdlog/spdlog.h>

namespace fleetd::server {

using core::DomainError;
using core::ErrorKind;
using nlohmann::json;

std::string Fleet::Impl::robot_status(const std::string& name) const {
  const auto* r = world.robot(name);
  if (!r) return "unknown";
  if (r->status == core::RobotStatus::out_of_service) return "out_of_service";
  const auto* live = sessions.find(name);
  if (live && live->lost) return "lost";
  if (live && live->paused) return "paused";
  if (exec.current(name)) return "busy";
  return "idle";
}

api::RobotView Fleet::Impl::robot_view(const core::RobotSpec& r) const {
  api::RobotView v;
  v.name = r.name;
  v.place = r.place;
  v.status = robot_status(r.name);
  if (const auto* live = sessions.find(r.name)) {
    v.connected = static_cast<bool>(live->conn);
    v.paused = live->paused;
    v.position = live->position;
    v.reported_place = live->reported_place;
  }
  if (auto cur = exec.current(r.name)) {
    v.current_action = exec.action_out(*cur);
    v.current_action->state = to_string(exec.dispatcher().state(*cur));
  }
  return v;
}

api::OperatorSnapshotView Fleet::Impl::snapshot() const {
  api::OperatorSnapshotView v;
  for (const auto& r : world.spec().robots) v.robots.push_back(robot_view(r));
  for (const auto& m : store.missions_with_status({"queued", "planning", "planned", "executing"}))
    v.missions.push_back({m.spec.id, std::string(core::to_string(m.spec.type)), m.status});
  if (exec.id()) v.plan = api::OperatorSnapshotView::Plan{exec.id(), exec.open(), exec.dispatcher().actions().size()};
  v.paused = halted;
  v.world = world.spec().name;
  return v;
}

void Fleet::Impl::arm_heartbeat() {
  if (heartbeat_timer) loop.cancel(heartbeat_timer);
  heartbeat_timer = loop.at(sessions.next_deadline(), [this] {
    heartbeat_timer = 0;
    check_heartbeats();
  });
}

void Fleet::Impl::check_heartbeats() {
  if (stopping) return;
  for (const auto& name : sessions.overdue([this](const std::string& n) { return exec.has_work(n); })) {
    LogScope scope(LogFields::of_robot(name));
    exec.update_ready(name);
    spdlog::warn("robot {} lost: no heartbeat for {} ms", name, cfg.heartbeat_timeout_ms);
    bus.publish(EventKind::robot_status, {{"robot", name}, {"status", "lost"}});
    // with work left in the plan, it is a breakdown: the fleet is re-planned without it
    if (exec.has_work(name)) {
      if (const auto* rs = world.robot(name); rs && rs->status != core::RobotStatus::out_of_service)
        world.set_robot_status(name, core::RobotStatus::lost);
      core::FailureReport rep;
      rep.kind = core::ReportKind::lost;
      rep.robot = name;
      replans.report(std::move(rep));
    }
  }
  arm_heartbeat();
}

void Fleet::Impl::back_from_lost(const std::string& name) {
  // a lost robot that talks again is back in service (the plan it was left out of stays as it is)
  if (const auto* rs = world.robot(name); rs && rs->status == core::RobotStatus::lost)
    world.set_robot_status(name, sessions.at(name).paused ? core::RobotStatus::paused : core::RobotStatus::idle);
  exec.update_ready(name);
  bus.publish(EventKind::robot_status, {{"robot", name}, {"status", robot_status(name)}});
  exec.pump();
}

Fleet::Impl::RobotFrame Fleet::Impl::parse_robot_frame(std::string_view text) {
  try {
    return api::robot::parse(text);
  } catch (const api::robot::ProtocolError& e) {
    return api::robot::error(e.code(), e.what(), e.field());
  } catch (const std::exception& e) {
    return api::robot::error("bad_message", std::string("the message cannot be read: ") + e.what());
  }
}

void Fleet::Impl::robot_message(const std::string& name, const std::shared_ptr<api::WsConnection>& conn,
                                const RobotFrame& frame) {
  if (stopping) return;
  LogScope scope(LogFields::of_robot(name));
  if (const auto* refused = std::get_if<std::string>(&frame)) {
    outbox.send(conn, *refused);  // in turn with what the kernel sends it
    return;
  }
  const auto& msg = std::get<api::robot::Inbound>(frame);
  if (auto* h = std::get_if<api::robot::Hello>(&msg)) return hello(name, conn, *h);
  if (!sessions.active(name, conn)) {
    outbox.send(conn, api::robot::error("hello_first", "say hello before anything else"));
    return;
  }
  if (sessions.seen(name)) back_from_lost(name);
  if (auto* hb = std::get_if<api::robot::Heartbeat>(&msg)) {
    auto& live = sessions.at(name);
    if (hb->x && hb->y) live.position = core::Position{*hb->x, *hb->y};
    if (!hb->place.empty()) live.reported_place = hb->place;
    json d = {{"robot", name}};
    if (!hb->place.empty()) d["reported_place"] = hb->place;
    if (const auto* rs = world.robot(name)) d["place"] = rs->place;
    if (live.position) d["position"] = {{"x", live.position->x}, {"y", live.position->y}};
    bus.transient(EventKind::robot_position, std::move(d));
    return;
  }
  std::string id;
  std::visit(
      [&](const auto& m) {
        if constexpr (requires { m.action_id; }) id = m.action_id;
      },
      msg);
  auto found = exec.resolve(name, id);
  if (!found.index) {
    outbox.send(conn, api::robot::error(found.code, found.message, "action_id"));
    return;
  }
  const auto index = *found.index;
  LogScope action_scope(LogFields::of_action(exec.action_out(index).mission, std::to_string(exec.id())));
  auto refusal = Dispatcher::Refusal::none;
  // a robot that restarted and resumes from its welcome may say again that it started what the welcome
  // lists as started: that is a repetition, not a report out of order (docs/robot-protocol.md, "Restarts")
  if (std::holds_alternative<api::robot::ActionStarted>(msg) && exec.dispatcher().state(index) == ActionState::started)
    return;
  if (std::holds_alternative<api::robot::ActionStarted>(msg)) {
    refusal = exec.started(name, index);
  } else if (std::holds_alternative<api::robot::ActionCompleted>(msg)) {
    refusal = exec.completed(name, index);
  } else if (auto* f = std::get_if<api::robot::ActionFailed>(&msg)) {
    // believed only if the plan and the map make it possible (report_checks.hpp)
    const auto& d = exec.dispatcher();
    if (auto bad = check_failure_report(*exec.world(), d.actions(), d.states(), index, world.spec(), *f)) {
      outbox.send(conn, api::robot::error(bad->code, bad->message, bad->field));
      return;
    }
    json detail = {{"reason", api::robot::to_string(f->reason)}};
    if (!f->message.empty()) detail["message"] = f->message;
    refusal = exec.failed(name, index, detail);
    if (refusal == Dispatcher::Refusal::none) action_failed(name, index, *f);
  }
  if (refusal != Dispatcher::Refusal::none) {
    static const char* codes[] = {"", "unknown_action", "not_your_action", "out_of_order"};
    outbox.send(conn,
                api::robot::error(codes[static_cast<int>(refusal)],
                                  "action " + id + " is " + std::string(to_string(exec.dispatcher().state(index))) +
                                      "; the report is ignored",
                                  "action_id"));
    return;
  }
  exec.settle();
}

void Fleet::Impl::action_failed(const std::string& robot, std::size_t index, const api::robot::ActionFailed& f) {
  using api::robot::FailureReason;
  if (f.reason == FailureReason::blocked) {
    core::FailureReport rep;
    rep.robot = robot;
    std::string why;
    if (!f.connection_from.empty()) {
      rep.kind = core::ReportKind::blocked_connection;
      rep.from = f.connection_from;
      rep.to = f.connection_to;
      why = "connection " + f.connection_from + "-" + f.connection_to + " blocked";
    } else {
      rep.kind = core::ReportKind::blocked_place;
      rep.place = f.place;
      why = "place " + f.place + " blocked";
    }
    rep.expires_in = world.block_reported(f.connection_from, f.connection_to, f.place, f.expires_in_s, why);
    arm_expiry();
    spdlog::warn("action {} failed: {}", exec.action_id(index), why);
    replans.report(std::move(rep));
    return;
  }
  if (f.reason == FailureReason::breakdown) {
    world.set_robot_status(robot, core::RobotStatus::out_of_service);
    bus.publish(EventKind::robot_status, {{"robot", robot}, {"status", "out_of_service"}});
    spdlog::warn("action {} failed: robot {} broke down", exec.action_id(index), robot);
    core::FailureReport rep;
    rep.kind = core::ReportKind::breakdown;
    rep.robot = robot;
    replans.report(std::move(rep));
    return;
  }
  const auto why = "robot " + robot + " failed: " + f.message;
  // the mission the action served fails for good; the rest is planned again
  exec.fail_mission_of(index, f.message);
  spdlog::warn("action {} failed: {}", exec.action_id(index), why);
  exec.drain(why);
}

void Fleet::Impl::hello(const std::string& name, const std::shared_ptr<api::WsConnection>& conn,
                        const api::robot::Hello& h) {
  if (h.robot != name) {
    outbox.send(conn, api::robot::error("robot_mismatch",
                                        "this connection is for robot '" + name + "', not '" + h.robot + "'", "robot"));
    return;
  }
  if (h.protocol != api::robot::kProtocolVersion) {
    outbox.send(conn, api::robot::error("unsupported_protocol",
                                        "this server speaks protocol " + std::to_string(api::robot::kProtocolVersion),
                                        "protocol"));
    return;
  }
  const bool was_lost = sessions.find(name) && sessions.find(name)->lost;
  sessions.attach(name, conn);
  sessions.seen(name);
  if (const auto* rs = world.robot(name); rs && rs->status == core::RobotStatus::lost)
    world.set_robot_status(name, sessions.at(name).paused ? core::RobotStatus::paused : core::RobotStatus::idle);
  if (!h.place.empty()) sessions.at(name).reported_place = h.place;
  // lost while entering a place, it was taken to be in either: now it says where it is
  if (!h.place.empty() && world.release_lost_hold(name)) after_world_edit();
  const auto* rs = world.robot(name);
  if (rs && !h.place.empty() && h.place != rs->place) {
    // A robot with nothing of the plan left (none in flight, none to come) is where it says, if the world
    // allows it there: the next plan starts from that place. With work left, the plan's place stands (its
    // routes were planned from it) and the claim is only shown (reported_place).
    const auto had = rs->place;
    if (exec.in_flight(name).empty() && !exec.has_work(name)) {
      try {
        world.edit(core::ElementKind::robot, name, [&](core::WorldElement e) {
          std::get<core::RobotSpec>(e).place = h.place;
          return e;
        });
        after_world_edit();
        spdlog::info("robot {} says it is in {}: fleetd moves it there from {}", name, h.place, had);
      } catch (const std::exception& e) {
        spdlog::warn("robot {} says it is in {}, which fleetd cannot take ({}); it stays in {}", name, h.place,
                     e.what(), had);
      }
    } else {
      spdlog::warn("robot {} says it is in {}, fleetd has it in {} (its plan goes on from there)", name, h.place, had);
    }
    rs = world.robot(name);
  }
  std::vector<api::robot::ActionOut> in_flight;
  for (auto i : exec.in_flight(name)) {
    in_flight.push_back(exec.action_out(i));
    in_flight.back().state = std::string(to_string(exec.dispatcher().state(i)));
  }
  outbox.send(conn, api::robot::welcome(name, rs ? rs->place : "", robot_status(name), cfg.heartbeat_timeout_ms,
                                        in_flight, sessions.at(name).paused || halted));
  spdlog::info("robot {} connected from {}", name, conn->remote());
  bus.publish(EventKind::robot_connection, {{"robot", name}, {"connected", true}, {"remote", conn->remote()}});
  if (was_lost) bus.publish(EventKind::robot_status, {{"robot", name}, {"status", robot_status(name)}});
  exec.update_ready(name);
  exec.pump();
}

void Fleet::Impl::robot_closed(const std::string& name, const std::shared_ptr<api::WsConnection>& conn) {
  if (!sessions.detach(name, conn)) return;
  LogScope scope(LogFields::of_robot(name));
  exec.update_ready(name);
  spdlog::info("robot {} disconnected", name);
  bus.publish(EventKind::robot_connection, {{"robot", name}, {"connected", false}});
}

// ============================================================================ Fleet: robots and sessions
api::FleetView Fleet::robots() const {
  // the views are copied on the kernel, and made JSON by the caller, off the kernel
  return impl_->loop.call([this] {
    api::FleetView out;
    out.robots.reserve(impl_->world.spec().robots.size());
    for (const auto& r : impl_->world.spec().robots) out.robots.push_back(impl_->robot_view(r));
    out.paused = impl_->halted;
    return out;
  });
}

api::RobotView Fleet::robot(const std::string& name) const {
  return impl_->loop.call([this, &name] {
    const auto* r = impl_->world.robot(name);
    if (!r) throw DomainError(ErrorKind::not_found, "not_found", "no robot '" + name + "'");
    return impl_->robot_view(*r);
  });
}

api::RobotView Fleet::pause_robot(const std::string& name, bool paused) {
  return impl_->loop.call([&] {
    auto& im = *impl_;
    const auto* rs = im.world.robot(name);
    if (!rs) throw DomainError(ErrorKind::not_found, "not_found", "no robot '" + name + "'");
    auto& live = im.sessions.at(name);
    if (live.paused != paused) {
      live.paused = paused;
      // durable: a paused robot stays paused across a restart, and planning leaves it out
      if (rs->status != core::RobotStatus::out_of_service)
        im.world.set_robot_status(name, paused ? core::RobotStatus::paused : core::RobotStatus::idle);
      im.exec.update_ready(name);
      im.sessions.send(name, paused ? api::robot::stop("paused by an operator") : api::robot::resume());
      im.bus.publish(EventKind::robot_status, {{"robot", name}, {"status", im.robot_status(name)}});
      if (!paused) {
        im.exec.pump();
        im.planning.request();
      }
    }
    return im.robot_view(*im.world.robot(name));
  });
}

bool Fleet::pause_fleet(bool paused) {
  return impl_->loop.call([&] {
    auto& im = *impl_;
    if (im.halted != paused) {
      im.halted = paused;
      im.exec.set_halted(paused);
      im.planning.set_halted(paused);
      for (const auto& r : im.world.spec().robots)
        im.sessions.send(r.name, paused ? api::robot::stop("emergency stop") : api::robot::resume());
      im.bus.publish(EventKind::fleet_status, {{"paused", paused}});
      spdlog::warn("fleet {}", paused ? "paused (emergency stop)" : "resumed");
      if (!paused) {
        im.exec.pump();
        im.planning.request();
      }
    }
    return im.halted;
  });
}

bool Fleet::has_robot(const std::string& name) const {
  return impl_->loop.call([this, &name] { return impl_->world.robot(name) != nullptr; });
}

api::WsHandlers Fleet::open_robot(const std::string& name, const std::shared_ptr<api::WsConnection>& conn) {
  auto* im = impl_.get();
  api::WsHandlers h;
  h.on_message = [im, name, conn](std::string_view text) {
    const auto received = im->clock.steady_now();
    // read here, on the I/O thread; handled on the kernel. The frame's handling time, queueing and commit
    // included, once it committed
    im->loop.post([im, name, conn, frame = Impl::parse_robot_frame(text)] { im->robot_message(name, conn, frame); },
                  [im, received](const std::exception_ptr&) {
                    im->metrics.robot_message(std::chrono::duration<double>(im->clock.steady_now() - received).count());
                  });
  };
  h.on_close = [im, name, conn] { im->loop.post([im, name, conn] { im->robot_closed(name, conn); }); };
  return h;
}

void Fleet::check_kinds(const std::string& kinds_csv) { (void)parse_event_kinds(kinds_csv); }

api::WsHandlers Fleet::open_operator(const std::string& kinds_csv, std::shared_ptr<api::WsConnection> conn) {
  auto kinds = parse_event_kinds(kinds_csv);
  auto* im = impl_.get();
  im->loop.call([&] {
    auto snap = im->snapshot();
    for (auto k : kinds.empty() ? std::set<EventKind>(all_event_kinds().begin(), all_event_kinds().end()) : kinds)
      snap.kinds.emplace_back(to_string(k));
    // sent here, before the stream is added: no event can come ahead of it
    conn->send(api::to_json(snap).dump(-1, ' ', false, json::error_handler_t::replace));
    if (!im->stopping) im->bus.add_operator(conn, std::move(kinds));
  });
  api::WsHandlers h;
  h.on_message = [conn](std::string_view) {
    conn->send(R"({"type":"error","code":"read_only","message":"the event stream takes no messages"})");
  };
  h.on_close = [im, id = conn->id()] { im->loop.post([im, id] { im->bus.remove_operator(id); }); };
  return h;
}

}  // namespace fleetd::server
