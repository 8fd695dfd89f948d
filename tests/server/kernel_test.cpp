// The kernel's components on their own, on a fake clock, with no sockets and no sleeps: the loop's units of
// work (nothing announced before its commit, nothing of a failed one), timers, robot sessions' heartbeats,
// block expiry, server ids; then the fleet with fake connections, where a re-plan runs on the worker pool
// while the kernel keeps serving, and its outcome is reconciled with what robots did meanwhile.
#include "server/src/events.hpp"
#include "server/src/kernel_loop.hpp"
#include "server/src/mission_intake.hpp"
#include "server/src/robot_sessions.hpp"
#include "server/src/world_service.hpp"

#include <fleetd/api/metrics.hpp>
#include <fleetd/core/error.hpp>
#include <fleetd/json/world_json.hpp>
#include <fleetd/server/fleet.hpp>
#include <fleetd/server/worker_pool.hpp>
#include <fleetd/storage/sqlite_store.hpp>

#include <nlohmann/json.hpp>

#include <gtest/gtest.h>

#include <condition_variable>
#include <future>
#include <mutex>
#include <set>

namespace fleetd::server {
namespace {

using nlohmann::json;
using namespace std::chrono_literals;

std::string source_path(const std::string& rel) { return std::string(FLEETD_SOURCE_DIR) + "/" + rel; }

/// A WebSocket connection that records what it is sent; tests wait for frames, never for time.
class FakeConnection final : public api::WsConnection {
 public:
  bool send(std::string text) override {
    {
      std::lock_guard lk(mu_);
      frames_.push_back(json::parse(text));
    }
    cv_.notify_all();
    return true;
  }
  void close(std::uint16_t code, std::string) override {
    std::lock_guard lk(mu_);
    closed_ = code;
  }
  [[nodiscard]] std::uint64_t id() const override { return id_; }
  [[nodiscard]] std::string remote() const override { return "test"; }

  /// The first frame from index `from` on that matches, waiting for it (a wide guard against a hang only).
  std::optional<json> wait_for(const std::function<bool(const json&)>& pred, std::size_t from = 0) {
    std::unique_lock lk(mu_);
    std::optional<json> found;
    cv_.wait_for(lk, 30s, [&] {
      for (std::size_t i = from; i < frames_.size(); ++i)
        if (pred(frames_[i])) {
          found = frames_[i];
          return true;
        }
      return false;
    });
    return found;
  }
  [[nodiscard]] std::vector<json> frames() const {
    std::lock_guard lk(mu_);
    return frames_;
  }
  [[nodiscard]] std::size_t size() const {
    std::lock_guard lk(mu_);
    return frames_.size();
  }

 private:
  static inline std::atomic<std::uint64_t> next_{1};
  std::uint64_t id_ = next_++;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::vector<json> frames_;
  std::optional<std::uint16_t> closed_;
};

auto of_type(const std::string& type) {
  return [type](const json& j) { return j.value("type", "") == type; };
}

// ---------------------------------------------------------------- the loop

struct Recorder {
  std::mutex mu;
  std::vector<std::string> log;
  void add(std::string s) {
    std::lock_guard lk(mu);
    log.push_back(std::move(s));
  }
  std::vector<std::string> get() {
    std::lock_guard lk(mu);
    return log;
  }
};

KernelLoop::UnitHooks recording_hooks(Recorder& r, std::atomic<bool>& fail_commit) {
  KernelLoop::UnitHooks h;
  h.begin = [&r] { r.add("begin"); };
  h.commit = [&r, &fail_commit] {
    if (fail_commit) throw std::runtime_error("disk full");
    r.add("commit");
  };
  h.flush = [&r] { r.add("flush"); };
  h.discard = [&r] { r.add("discard"); };
  h.checkpoint = [&r] { return std::function<void()>([&r] { r.add("undo"); }); };
  return h;
}

TEST(KernelLoop, AnswersAfterTheCommitAndAnnouncesOnlyThen) {
  core::FakeClock clock;
  KernelLoop loop(clock);
  Recorder r;
  std::atomic<bool> fail{false};
  loop.start(recording_hooks(r, fail));
  auto v = loop.call([&r] {
    r.add("task");
    return 42;
  });
  r.add("answered");
  EXPECT_EQ(v, 42);
  const std::vector<std::string> expected = {"begin", "task", "commit", "flush", "answered"};
  EXPECT_EQ(r.get(), expected);
  loop.stop();
  EXPECT_FALSE(loop.post([] {})) << "a stopped loop takes nothing";
}

TEST(KernelLoop, AFailedCommitAnnouncesNothingAndTellsTheCaller) {
  core::FakeClock clock;
  KernelLoop loop(clock);
  Recorder r;
  std::atomic<bool> fail{true};
  loop.start(recording_hooks(r, fail));
  try {
    loop.call([&r] { r.add("task"); });
    ADD_FAILURE() << "a call whose unit was not committed succeeded";
  } catch (const core::DomainError& e) {
    EXPECT_EQ(e.kind(), core::ErrorKind::unavailable);
    EXPECT_EQ(e.code(), "storage_failed");
    EXPECT_NE(std::string(e.what()).find("disk full"), std::string::npos) << e.what();
  }
  const std::vector<std::string> expected = {"begin", "task", "discard"};
  EXPECT_EQ(r.get(), expected) << "no flush after a failed commit";
  fail = false;
  loop.call([] {});
  EXPECT_EQ(r.get().back(), "flush") << "the next unit is announced again";
}

TEST(KernelLoop, ATaskThatThrowsHasWhatItQueuedForgottenAndTheOthersGoOn) {
  core::FakeClock clock;
  KernelLoop loop(clock);
  Recorder r;
  std::atomic<bool> fail{false};
  loop.start(recording_hooks(r, fail));
  EXPECT_THROW(loop.call([]() -> int { throw core::DomainError(core::ErrorKind::bad_input, "bad_value", "no"); }),
               core::DomainError);
  auto log = r.get();
  ASSERT_GE(log.size(), 3u);
  EXPECT_EQ(log[1], "undo");
  EXPECT_EQ(log[2], "commit");
  EXPECT_EQ(loop.call([] { return 7; }), 7);
}

TEST(KernelLoop, AHeavyUnitRunsAloneAfterTheLightOnesBeforeItCommittedAndReadsSeeItsResult) {
  core::FakeClock clock;
  KernelLoop loop(clock);
  Recorder r;
  std::atomic<bool> fail{false};
  int state = 1;  // the kernel's own state: touched on the loop thread only
  loop.start(recording_hooks(r, fail));
  std::promise<void> entered, release;
  auto released = release.get_future().share();
  loop.post([&] {
    r.add("light");
    state = 2;
  });
  loop.post_heavy([&, released] {
    r.add("heavy");
    entered.set_value();
    released.wait();
    state = 3;
  });
  entered.get_future().wait();
  // a read from another thread while the heavy unit runs: queued behind it, it sees what the unit committed
  auto read = std::async(std::launch::async, [&] {
    return loop.call([&] {
      r.add("read");
      return state;
    });
  });
  release.set_value();
  EXPECT_EQ(read.get(), 3) << "the read ran after the heavy unit";
  loop.drain();
  auto log = r.get();
  const std::vector<std::string> first = {"begin",  "light", "commit", "flush", "begin",  "heavy",
                                          "commit", "flush", "begin",  "read",  "commit", "flush"};
  ASSERT_GE(log.size(), first.size());
  EXPECT_EQ(std::vector<std::string>(log.begin(), log.begin() + static_cast<std::ptrdiff_t>(first.size())), first)
      << "the heavy task in a unit of its own, after the light one committed, and the read in the next unit";
}

TEST(KernelLoop, TimersFireWhenTheFakeClockReachesThem) {
  core::FakeClock clock;
  KernelLoop loop(clock);
  clock.on_advance([&loop] { loop.wake(); });
  Recorder r;
  std::atomic<bool> fail{false};
  loop.start(recording_hooks(r, fail));
  std::promise<void> fired;
  std::atomic<int> count{0};
  loop.after(100ms, [&] {
    ++count;
    fired.set_value();
  });
  auto cancelled = loop.after(50ms, [&] { ++count; });
  loop.cancel(cancelled);
  clock.advance(60ms);
  loop.drain();
  EXPECT_EQ(count, 0) << "neither the cancelled timer nor the later one fired";
  clock.advance(50ms);
  ASSERT_EQ(fired.get_future().wait_for(30s), std::future_status::ready);
  loop.drain();
  EXPECT_EQ(count, 1);
}

// ---------------------------------------------------------------- sessions, world, ids

/// Sessions of robots a, b and c (a heartbeat timeout of 1 s), none connected yet.
struct SessionsOfThree {
  core::FakeClock clock;
  Outbox outbox;
  RobotSessions sessions{clock, 1000ms, outbox};
  core::WorldSpec spec = [] {
    core::WorldSpec w;
    w.robots.resize(3);
    w.robots[0].name = "a";
    w.robots[1].name = "b";
    w.robots[2].name = "c";
    return w;
  }();
  SessionsOfThree() { sessions.sync(spec); }
};

TEST(RobotSessions, ASilentSessionIsLostAndAnOfflineRobotOnlyWithWork) {
  SessionsOfThree three;
  auto& [clock, outbox, sessions, spec] = three;
  auto conn = std::make_shared<FakeConnection>();
  sessions.attach("a", conn);
  const std::set<std::string> with_work = {"b"};
  auto has_work = [&](const std::string& n) { return with_work.count(n) > 0; };
  clock.advance(999ms);
  EXPECT_TRUE(sessions.overdue(has_work).empty());
  clock.advance(1ms);
  // a: silent on an open session; c: offline with nothing to do
  EXPECT_EQ(sessions.overdue(has_work), (std::vector<std::string>{"a"}));
  // b: never connected but has work: lost once the first-connect grace has passed too
  clock.advance(RobotSessions::kFirstConnectGrace - 1000ms - 1ms);
  EXPECT_TRUE(sessions.overdue(has_work).empty());
  clock.advance(1ms);
  EXPECT_EQ(sessions.overdue(has_work), (std::vector<std::string>{"b"}));
  EXPECT_FALSE(sessions.ready("a"));
  EXPECT_TRUE(sessions.overdue(has_work).empty()) << "each is lost once";
  EXPECT_TRUE(sessions.seen("a")) << "heard again: back";
  EXPECT_TRUE(sessions.ready("a"));
  sessions.send("a", "hi");
  sessions.send("c", "nobody listens");
  EXPECT_EQ(outbox.take_frames().size(), 1u);
}

// The connected-robots gauge is read after every unit of work: a count kept as sessions come and go, which
// must agree with the sessions themselves through replacements, stale closes, world edits and shutdown.
TEST(RobotSessions, TheConnectedCountFollowsTheSessions) {
  SessionsOfThree three;
  auto& [clock, outbox, sessions, spec] = three;
  auto first = std::make_shared<FakeConnection>(), second = std::make_shared<FakeConnection>();
  auto other = std::make_shared<FakeConnection>();
  EXPECT_EQ(sessions.connected(), 0u);
  sessions.attach("a", first);
  sessions.attach("b", other);
  EXPECT_EQ(sessions.connected(), 2u);
  sessions.attach("a", second);  // replaces a's session: still one robot
  EXPECT_EQ(sessions.connected(), 2u);
  EXPECT_FALSE(sessions.detach("a", first)) << "the replaced session's close";
  EXPECT_EQ(sessions.connected(), 2u);
  EXPECT_TRUE(sessions.detach("a", second));
  EXPECT_EQ(sessions.connected(), 1u);
  EXPECT_FALSE(sessions.detach("a", second)) << "closed twice";
  EXPECT_EQ(sessions.connected(), 1u);
  spec.robots.erase(spec.robots.begin() + 1);  // b leaves the world while connected
  sessions.sync(spec);
  EXPECT_EQ(sessions.connected(), 0u);
  sessions.attach("c", other);
  EXPECT_EQ(sessions.connected(), 1u);
  sessions.close_all(1001, "bye");
  EXPECT_EQ(sessions.connected(), 0u);
}

// The kernel's heartbeat timer is armed at next_deadline(): a deadline that is never in the past, whoever is
// away, or the timer fires again at once for ever (an idle fleetd with an offline robot spun its kernel).
TEST(RobotSessions, TheNextDeadlineIsNeverInThePast) {
  core::FakeClock clock;
  Outbox outbox;
  RobotSessions sessions(clock, 1000ms, outbox);
  core::WorldSpec spec;
  spec.robots.resize(2);
  spec.robots[0].name = "a";
  spec.robots[1].name = "never";
  sessions.sync(spec);
  auto conn = std::make_shared<FakeConnection>();
  sessions.attach("a", conn);
  EXPECT_EQ(sessions.next_deadline(), clock.steady_now() + 1000ms) << "a's silence";
  sessions.detach("a", conn);  // a leaves with nothing to do; "never" never came
  auto nothing = [](const std::string&) { return false; };
  for (int i = 0; i < 30; ++i) {
    clock.advance(500ms);
    EXPECT_TRUE(sessions.overdue(nothing).empty()) << "offline with nothing to do is not lost";
    EXPECT_GT(sessions.next_deadline(), clock.steady_now()) << "after " << (i + 1) * 500 << " ms";
  }
  // given work while away: lost at the next look, within a timeout
  const auto look = sessions.next_deadline();
  EXPECT_LE(look, clock.steady_now() + 1000ms);
  clock.advance(std::chrono::ceil<std::chrono::milliseconds>(look - clock.steady_now()));
  EXPECT_EQ(sessions.overdue([](const std::string& n) { return n == "a"; }), (std::vector<std::string>{"a"}));
}

struct WorldFixture : ::testing::Test {
  core::FakeClock clock;
  std::unique_ptr<storage::Store> store = storage::open_sqlite_store(":memory:");
  Outbox outbox;
  EventBus bus{*store, clock, outbox};
  WorldService world{*store, bus, clock};
  void SetUp() override {
    auto w = fleetd::json::load_world_file(source_path("config/worlds/paper-6x6.json"));
    store->save_world(w.spec());
    world.load(w.spec());
  }
};

TEST_F(WorldFixture, ABlockWithAnExpiryLiftsWhenTheClockReachesIt) {
  auto r = world.set_blocked(core::ElementKind::place, "corridor103", true, 2.5);
  ASSERT_TRUE(r.report);
  EXPECT_EQ(r.report->place, "corridor103");
  EXPECT_EQ(r.report->expires_in, 2500);
  ASSERT_TRUE(world.next_expiry());
  EXPECT_EQ(*world.next_expiry(), clock.steady_now() + 2500ms);
  clock.advance(2499ms);
  EXPECT_FALSE(world.lift_expired());
  clock.advance(1ms);
  EXPECT_TRUE(world.lift_expired());
  const auto stored = store->load_world();
  ASSERT_TRUE(stored);
  for (const auto& p : stored->places) {
    if (p.name == "corridor103") {
      EXPECT_FALSE(p.blocked) << "the store has it unblocked";
    }
  }
  auto events = outbox.take_events();
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[1].kind, EventKind::world_changed);
  EXPECT_NE(events[1].data["reason"].get<std::string>().find("expired"), std::string::npos);
  EXPECT_GT(events[1].seq, events[0].seq) << "both are stored, in order";
}

TEST_F(WorldFixture, EditsAreRefusedWithTypedErrors) {
  try {
    (void)world.element(core::ElementKind::robot, "nobody");
    ADD_FAILURE();
  } catch (const core::DomainError& e) {
    EXPECT_EQ(e.kind(), core::ErrorKind::not_found);
  }
  try {
    core::RobotSpec twin;
    twin.name = "robot1";
    twin.place = "corridor101";
    (void)world.add(twin);
    ADD_FAILURE();
  } catch (const core::DomainError& e) {
    EXPECT_EQ(e.kind(), core::ErrorKind::conflict);
    EXPECT_EQ(e.code(), "duplicate_id");
  }
  try {
    (void)world.edit(core::ElementKind::robot, "robot1", [](core::WorldElement e) {
      std::get<core::RobotSpec>(e).name = "robot9";
      return e;
    });
    ADD_FAILURE();
  } catch (const core::DomainError& e) {
    EXPECT_EQ(e.kind(), core::ErrorKind::bad_input);
    EXPECT_EQ(e.field(), "name");
  }
  try {
    (void)world.edit(core::ElementKind::robot, "robot1", [](const core::WorldElement&) -> core::WorldElement {
      throw core::DomainError(core::ErrorKind::bad_input, "bad_value", "the edit itself says no", "speed");
    });
    ADD_FAILURE();
  } catch (const core::DomainError& e) {
    EXPECT_EQ(e.field(), "speed");
  }
  EXPECT_TRUE(outbox.take_events().empty()) << "nothing refused is announced";
  EXPECT_EQ(store->load_world()->robots, world.spec().robots) << "and nothing of it is stored";
}

TEST_F(WorldFixture, AnEditChangesTheElementItGetsAndIsStoredAndAnnounced) {
  const auto before = std::get<core::RobotSpec>(world.element(core::ElementKind::robot, "robot1"));
  auto after = world.edit(core::ElementKind::robot, "robot1", [&](core::WorldElement e) {
    EXPECT_EQ(std::get<core::RobotSpec>(e), before) << "the edit gets the element as it is";
    std::get<core::RobotSpec>(e).speed = before.speed * 2;
    return e;
  });
  EXPECT_EQ(std::get<core::RobotSpec>(after).speed, before.speed * 2);
  const auto stored = store->load_world();
  ASSERT_TRUE(stored);
  EXPECT_EQ(stored->robots, world.spec().robots);
  EXPECT_EQ(world.spec().robots.front().speed, before.speed * 2);
  auto events = outbox.take_events();
  ASSERT_EQ(events.size(), 1U);
  EXPECT_EQ(events[0].kind, EventKind::world_changed);
  // a connection is found either way round, by "from/to"
  const auto& c = world.spec().connections.front();
  EXPECT_EQ(core::name_of(world.element(core::ElementKind::connection, c.to + "/" + c.from)), c.from + "/" + c.to);
  EXPECT_EQ(world.elements(core::ElementKind::object).objects, world.spec().objects);
  EXPECT_TRUE(world.elements(core::ElementKind::object).places.empty());
}

TEST(MissionIds, UniqueAndIncreasingOnAFakeClockEvenWhenItStandsStill) {
  core::FakeClock clock;
  MissionIds a(clock, 7), b(clock, 7);
  std::string last;
  std::set<std::string> seen;
  for (int i = 0; i < 2000; ++i) {
    auto id = a.next();
    EXPECT_GT(id, last);
    EXPECT_TRUE(seen.insert(id).second);
    last = id;
    if (i % 500 == 0) clock.advance(1ms);
  }
  MissionIds c(clock, 7);
  EXPECT_EQ(b.next().substr(0, 13), c.next().substr(0, 13)) << "the same clock: the same millisecond prefix";
}

// ---------------------------------------------------------------- the fleet on a fake clock

/// A Store that forwards to SQLite and fails its commits while told to.
class FailingStore final : public storage::Store {
 public:
  explicit FailingStore(std::unique_ptr<storage::Store> s) : s_(std::move(s)) {}
  std::atomic<bool> fail{false};
  void save_world(const core::WorldSpec& w) override { s_->save_world(w); }
  std::optional<core::WorldSpec> load_world() override { return s_->load_world(); }
  bool set_robot_state(std::string_view r, std::string_view p, core::RobotStatus st) override {
    return s_->set_robot_state(r, p, st);
  }
  bool set_connection_blocked(std::string_view f, std::string_view t, bool b) override {
    return s_->set_connection_blocked(f, t, b);
  }
  bool set_place_blocked(std::string_view p, bool b) override { return s_->set_place_blocked(p, b); }
  bool set_object_location(std::string_view o, std::string_view p, std::string_view u) override {
    return s_->set_object_location(o, p, u);
  }
  std::vector<std::int64_t> insert_missions(const std::vector<storage::MissionRecord>& m,
                                            const std::vector<storage::NewEvent>& e) override {
    return s_->insert_missions(m, e);
  }
  bool update_mission_status(std::string_view id, std::string_view st, std::string_view r) override {
    return s_->update_mission_status(id, st, r);
  }
  void update_mission_statuses(const std::vector<storage::MissionStatusUpdate>& u) override {
    s_->update_mission_statuses(u);
  }
  std::optional<storage::MissionRecord> get_mission(std::string_view id) override { return s_->get_mission(id); }
  storage::MissionPage list_missions(const storage::MissionFilter& f, std::int64_t l, std::int64_t o) override {
    return s_->list_missions(f, l, o);
  }
  std::vector<storage::MissionRecord> missions_with_status(const std::vector<std::string>& s) override {
    return s_->missions_with_status(s);
  }
  std::int64_t save_plan(const storage::PlanRecord& p, const std::vector<storage::MissionStatusUpdate>& u) override {
    return s_->save_plan(p, u);
  }
  std::int64_t stage_plan(const storage::PlanRecord& p) override { return s_->stage_plan(p); }
  void activate_plan(std::int64_t id, std::int64_t at) override { s_->activate_plan(id, at); }
  bool discard_staged_plan(std::int64_t id) override { return s_->discard_staged_plan(id); }
  std::int64_t discard_staged_plans() override { return s_->discard_staged_plans(); }
  std::optional<storage::PlanRecord> current_plan() override { return s_->current_plan(); }
  std::optional<storage::PlanRecord> get_plan(std::int64_t id) override { return s_->get_plan(id); }
  storage::PlanPage list_plans(std::int64_t l, std::int64_t o) override { return s_->list_plans(l, o); }
  bool update_action_state(std::int64_t p, std::int64_t s, std::string_view st) override {
    return s_->update_action_state(p, s, st);
  }
  std::int64_t cancel_pending_actions(std::int64_t p) override { return s_->cancel_pending_actions(p); }
  std::int64_t append_event(std::string_view k, std::string_view p) override { return s_->append_event(k, p); }
  std::vector<storage::EventRecord> events_since(std::int64_t a, std::int64_t l) override {
    return s_->events_since(a, l);
  }
  void begin_batch() override { s_->begin_batch(); }
  void commit_batch() override {
    if (fail) {
      s_->rollback_batch();
      throw storage::StoreError(storage::StoreError::Kind::other, "disk I/O error (injected)");
    }
    s_->commit_batch();
  }
  void rollback_batch() override { s_->rollback_batch(); }

 private:
  std::unique_ptr<storage::Store> s_;
};

struct FleetFixture : ::testing::Test {
  core::FakeClock clock;
  FailingStore store{storage::open_sqlite_store(":memory:")};
  WorkerPool pool{1};
  api::Metrics metrics;
  Config cfg = [] {
    Config c;
    c.world_file = source_path("config/worlds/paper-6x6.json");
    c.batch_window_ms = 5;
    c.heartbeat_timeout_ms = 60'000;
    return c;
  }();
  std::unique_ptr<Fleet> fleet;
  void SetUp() override {
    fleet = std::make_unique<Fleet>(cfg, store, pool, metrics, clock);
    fleet->start();
  }
  void TearDown() override {
    fleet->stop();
    pool.stop();
  }
  std::shared_ptr<FakeConnection> robot(const std::string& name, api::WsHandlers& h) {
    auto conn = std::make_shared<FakeConnection>();
    h = fleet->open_robot(name, conn);
    h.on_message(json{{"type", "hello"}, {"robot", name}, {"protocol", 1}}.dump());
    EXPECT_TRUE(conn->wait_for(of_type("welcome")));
    return conn;
  }
  /// robot1 and robot2 connected, robot1 sent far (corridor3601) and robot2 to `place2`, both started on their
  /// first action.
  struct UnderWay {
    api::WsHandlers h1, h2;
    std::shared_ptr<FakeConnection> r1, r2;
    json a1, a2;  // their first actions
  };
  void under_way(UnderWay& u, const std::string& place2 = "corridor3605") {
    u.r1 = robot("robot1", u.h1);
    u.r2 = robot("robot2", u.h2);
    auto go = [](std::string id, std::string place, std::string robot) {
      core::MissionSpec m;
      m.id = std::move(id);
      m.type = core::MissionType::go_to;
      m.place = std::move(place);
      m.robot = std::move(robot);
      return m;
    };
    (void)fleet->submit({{go("far1", "corridor3601", "robot1"), go("far2", place2, "robot2")}});
    fleet->drain();
    clock.advance(10ms);  // the batch window: the round starts, on the pool
    auto a1 = u.r1->wait_for(of_type("action"));
    auto a2 = u.r2->wait_for(of_type("action"));
    ASSERT_TRUE(a1 && a2) << "both robots were given their first action";
    u.a1 = *a1;
    u.a2 = *a2;
    u.h1.on_message(json{{"type", "action_started"}, {"action_id", u.a1["id"]}}.dump());
    u.h2.on_message(json{{"type", "action_started"}, {"action_id", u.a2["id"]}}.dump());
    fleet->drain();
  }
};

TEST_F(FleetFixture, AFailedCommitIsReportedAndNothingOfItIsAnnounced) {
  auto op = std::make_shared<FakeConnection>();
  auto h = fleet->open_operator("", op);
  ASSERT_TRUE(op->wait_for(of_type("snapshot")));
  const auto before = store.events_since(0, 1000).size();
  store.fail = true;
  try {
    (void)fleet->pause_robot("robot1", true);
    ADD_FAILURE() << "a change that was not stored was answered as done";
  } catch (const core::DomainError& e) {
    EXPECT_EQ(e.kind(), core::ErrorKind::unavailable);
    EXPECT_EQ(e.code(), "storage_failed");
  }
  store.fail = false;
  fleet->drain();
  EXPECT_EQ(store.events_since(0, 1000).size(), before) << "nothing of the failed unit is stored";
  for (const auto& f : op->frames()) EXPECT_NE(f.value("kind", ""), "robot_status") << f.dump();
  (void)fleet->pause_fleet(true);
  EXPECT_TRUE(op->wait_for([](const json& j) { return j.value("kind", "") == "fleet_status"; }))
      << "the next committed unit is announced";
}

// The robots' gauges look at every robot: counted at most every 250 ms, and a change within that is counted
// once it has passed (a timer on the injected clock), not lost.
TEST_F(FleetFixture, TheRobotGaugesAreCountedAtMostEveryQuarterSecondAndMissNoChange) {
  api::WsHandlers h1;
  auto r1 = robot("robot1", h1);
  fleet->drain();
  clock.advance(300ms);  // a count the hello's unit put off is made
  fleet->drain();
  fleet->drain();
  const auto paused = [&] { return metrics.value("fleetd_robots", {{"status", "paused"}}); };
  EXPECT_EQ(paused(), 0.0);
  (void)fleet->pause_robot("robot1", true);
  fleet->drain();
  EXPECT_EQ(paused(), 0.0) << "counted again within 250 ms of the last count";
  clock.advance(250ms);
  fleet->drain();
  fleet->drain();  // the timer's unit, then its after_unit
  EXPECT_EQ(paused(), 1.0) << "the change is counted once the 250 ms have passed";
}

TEST_F(FleetFixture, AReplanRunsOnThePoolWhileTheKernelServesAndKeepsWhatRobotsDidMeanwhile) {
  auto op = std::make_shared<FakeConnection>();
  auto hop = fleet->open_operator("replan,mission_status", op);
  UnderWay u;
  under_way(u, "corridor101");  // robot2's way (stem 2 to stem 1) crosses no other robot's
  if (HasFatalFailure()) return;
  auto& [h1, h2, r1, r2, a1v, a2v] = u;
  const auto a1 = &a1v, a2 = &a2v;

  // hold the pool's only worker: the re-plan will wait for it
  std::promise<void> gate;
  auto gate_open = gate.get_future().share();
  std::promise<void> holding;
  pool.submit([gate_open, &holding] {
    holding.set_value();
    gate_open.wait();
  });
  holding.get_future().wait();
  const auto& args = (*a1)["args"];
  h1.on_message(json{{"type", "action_failed"},
                     {"action_id", (*a1)["id"]},
                     {"reason", "blocked"},
                     {"connection", {{"from", args.value("from", "")}, {"to", args.value("to", "")}}}}
                    .dump());
  fleet->drain();
  clock.advance(60ms);  // the report window: the re-plan starts
  fleet->drain();
  // the kernel answers while the re-plan waits for the pool
  auto health = std::async(std::launch::async, [this] { return fleet->health(); });
  ASSERT_EQ(health.wait_for(30s), std::future_status::ready) << "the kernel waited for the re-plan";
  EXPECT_TRUE(health.get().replanning);
  // robot2 finishes its carried action meanwhile; nothing new is released while the re-plan runs
  const auto r2_frames = r2->size();
  h2.on_message(json{{"type", "action_completed"}, {"action_id", (*a2)["id"]}}.dump());
  fleet->drain();
  EXPECT_EQ(r2->size(), r2_frames) << "no action released during the re-plan";
  gate.set_value();
  auto replan = op->wait_for([](const json& j) { return j.value("kind", "") == "replan"; });
  ASSERT_TRUE(replan);
  EXPECT_EQ((*replan)["data"]["mode"], "policy") << replan->dump();
  // reconciled: robot2's action counts as done and its next one is released, not cancelled
  auto next = r2->wait_for(of_type("action"), r2_frames);
  ASSERT_TRUE(next) << "robot2 got its next action after the re-plan; it had: " << json(r2->frames()).dump();
  EXPECT_NE((*next)["id"], (*a2)["id"]);
  for (const auto& f : r2->frames()) EXPECT_NE(f.value("type", ""), "cancel") << f.dump();
}

TEST_F(FleetFixture, AnOutcomeMadeStaleMeanwhileIsPlannedAgainFromTheStateNow) {
  auto op = std::make_shared<FakeConnection>();
  auto hop = fleet->open_operator("replan", op);
  UnderWay u;
  under_way(u);
  if (HasFatalFailure()) return;
  auto& [h1, h2, r1, r2, a1v, a2v] = u;
  const auto a1 = &a1v, a2 = &a2v;
  std::promise<void> gate;
  auto gate_open = gate.get_future().share();
  std::promise<void> holding;
  pool.submit([gate_open, &holding] {
    holding.set_value();
    gate_open.wait();
  });
  holding.get_future().wait();
  const auto& args = (*a1)["args"];
  h1.on_message(json{{"type", "action_failed"},
                     {"action_id", (*a1)["id"]},
                     {"reason", "blocked"},
                     {"connection", {{"from", args.value("from", "")}, {"to", args.value("to", "")}}}}
                    .dump());
  fleet->drain();
  clock.advance(60ms);
  fleet->drain();
  // while the group re-plan waits, robot2 breaks down on its carried action: the outcome is stale
  h2.on_message(json{{"type", "action_failed"}, {"action_id", (*a2)["id"]}, {"reason", "breakdown"}}.dump());
  fleet->drain();
  gate.set_value();
  auto replan = op->wait_for([](const json& j) { return j.value("kind", "") == "replan"; });
  ASSERT_TRUE(replan);
  const auto reports = (*replan)["data"]["reports"].get<std::string>();
  EXPECT_NE(reports.find("robot1"), std::string::npos) << reports;
  EXPECT_NE(reports.find("breakdown robot2"), std::string::npos) << "one re-plan took both reports: " << reports;
  EXPECT_EQ((*replan)["data"]["scope"], "fleet");
  fleet->drain();
  std::size_t replans = 0;
  for (const auto& f : op->frames()) replans += f.value("kind", "") == "replan";
  EXPECT_EQ(replans, 1u) << "the stale outcome was dropped, not applied";
  // the stale outcome's plan had been staged in the store: it is deleted on the pool (FIFO, one worker)
  std::promise<void> flushed;
  pool.submit([&flushed] { flushed.set_value(); });
  flushed.get_future().wait();
  EXPECT_EQ(store.discard_staged_plans(), 0) << "nothing is left staged";
  const auto plans = store.list_plans(10, 0);
  ASSERT_EQ(plans.total, 2) << "the first plan and the re-plan that replaced it";
  const auto first = store.get_plan(plans.plans.back().id);
  ASSERT_TRUE(first && first->superseded_by);
  for (const auto& a : first->actions) EXPECT_NE(a.state, "pending") << "a replaced plan has nothing pending";
}

// After a re-plan a carried action keeps the id its robot knows it by; the new plan's own ids are
// "<plan>.<index>", parsed rather than kept in a map. Neither the carried action's index under the new plan's
// prefix nor a spelling with a leading zero names an action.
TEST_F(FleetFixture, ACarriedActionKeepsItsIdAndOnlyTheIdsGivenNameActions) {
  auto op = std::make_shared<FakeConnection>();
  auto hop = fleet->open_operator("replan", op);
  UnderWay u;
  under_way(u);
  if (HasFatalFailure()) return;
  auto& [h1, h2, r1, r2, a1v, a2v] = u;
  const auto a1 = &a1v, a2 = &a2v;
  (void)fleet->request_replan();
  fleet->drain();
  clock.advance(60ms);  // the report window
  auto replan = op->wait_for([](const json& j) { return j.value("kind", "") == "replan"; });
  ASSERT_TRUE(replan);
  fleet->drain();
  const auto plan = (*replan)["data"]["plan"].get<std::int64_t>();
  const auto old_id = (*a2)["id"].get<std::string>();
  ASSERT_NE(old_id.rfind(std::to_string(plan) + ".", 0), 0u) << "the carried id is the old plan's";
  auto error_for = [&](const std::string& id) -> std::string {
    const auto before = r2->size();
    h2.on_message(json{{"type", "action_completed"}, {"action_id", id}}.dump());
    fleet->drain();
    for (std::size_t k = before; k < r2->size(); ++k)
      if (const auto f = r2->frames()[k]; f.value("type", "") == "error") return f.value("code", "");
    return "";
  };
  // the carried actions are the new plan's first ones: index 0 and 1 are robot1's and robot2's
  EXPECT_EQ(error_for(std::to_string(plan) + ".0"), "unknown_action");
  EXPECT_EQ(error_for(std::to_string(plan) + ".1"), "unknown_action");
  EXPECT_EQ(error_for(std::to_string(plan) + ".01"), "unknown_action");
  EXPECT_EQ(error_for(std::to_string(plan) + "."), "unknown_action");
  EXPECT_EQ(error_for(old_id), "") << "the carried action completes by the id robot2 was given";
  auto next = r2->wait_for([&](const json& f) { return f.value("type", "") == "action" && f["id"] != old_id; });
  ASSERT_TRUE(next) << json(r2->frames()).dump();
  const auto next_id = (*next)["id"].get<std::string>();
  EXPECT_EQ(next_id.rfind(std::to_string(plan) + ".", 0), 0u) << next_id;
  EXPECT_EQ(error_for(std::to_string(plan) + ".999999"), "unknown_action") << "an index past the plan's";
  EXPECT_EQ(error_for((*a1)["id"].get<std::string>()), "not_your_action");
}

TEST(FleetStart, APlanLeftStagedByAStoppedFleetdIsDiscardedAndTheCurrentOneKept) {
  core::FakeClock clock;
  auto store = storage::open_sqlite_store(":memory:");
  WorkerPool pool{1};
  api::Metrics metrics;
  Config cfg;
  cfg.world_file = source_path("config/worlds/paper-6x6.json");
  storage::PlanRecord current;
  current.status = core::PlanStatus::complete;
  const auto current_id = store->save_plan(current);
  storage::PlanRecord left;
  left.status = core::PlanStatus::complete;
  const auto staged = store->stage_plan(left);
  {
    Fleet fleet(cfg, *store, pool, metrics, clock);
    fleet.start();
    fleet.stop();
  }
  EXPECT_FALSE(store->discard_staged_plan(staged)) << "the start discarded it";
  EXPECT_EQ(store->current_plan()->id, current_id);
  EXPECT_EQ(store->list_plans(10, 0).total, 1);
  pool.stop();
}

}  // namespace
}  // namespace fleetd::server
