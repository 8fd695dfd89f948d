// fleetsim's parts without a network: the occupancy tracker that judges safety, and the failure flags and
// scenario file that drive it. (The end-to-end runs are clients/fleetsim/fleetsim_test.sh.)
#include "fleetsim/occupancy.hpp"
#include "fleetsim/options.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>

namespace fleetsim {
namespace {

TEST(Occupancy, FollowingIntoAPlaceJustLeftIsSafe) {
  Occupancy o;
  o.place("r1", "a");
  o.place("r2", "b");
  EXPECT_FALSE(o.start_move("r2", "b", "c"));
  o.end_move("r2", "b", "c");
  EXPECT_FALSE(o.start_move("r1", "a", "b"));  // b was released when r2's move ended
  o.end_move("r1", "a", "b");
  EXPECT_TRUE(o.violations().empty());
  EXPECT_EQ(o.held_by("r1"), (std::set<std::string>{"b"}));
  EXPECT_EQ(o.occupants("a"), std::set<std::string>{});
}

// A robot fleetsim does not simulate is followed through fleetd's events, which may arrive a little after
// the action of a simulated robot that depends on them: a move into its place is judged when the move ends.
TEST(Occupancy, AFollowedRobotThatLeavesDuringTheMoveIsNoViolation) {
  Occupancy o;
  o.place("sim1", "a");
  o.place("real", "b");
  o.follow("real");
  EXPECT_FALSE(o.start_move("sim1", "a", "b"));  // real's action_completed out of b has not arrived yet
  EXPECT_FALSE(o.start_move("real", "b", "c"));
  EXPECT_FALSE(o.end_move("real", "b", "c"));
  EXPECT_FALSE(o.end_move("sim1", "a", "b"));
  EXPECT_TRUE(o.violations().empty());
  EXPECT_EQ(o.occupants("b"), std::set<std::string>{"sim1"});
}

TEST(Occupancy, AFollowedRobotThatStaysForTheWholeMoveIsAViolation) {
  Occupancy o;
  o.place("sim1", "a");
  o.place("real", "b");
  o.follow("real");
  EXPECT_FALSE(o.start_move("sim1", "a", "b"));
  auto v = o.end_move("sim1", "a", "b");
  ASSERT_TRUE(v);
  EXPECT_NE(v->find("sim1 moves into b"), std::string::npos) << *v;
  EXPECT_NE(v->find("real"), std::string::npos) << *v;
  EXPECT_EQ(o.violations().size(), 1U);
  // and the other way round: the followed robot's move into a simulated robot's place
  Occupancy p;
  p.place("sim1", "b");
  p.place("real", "a");
  p.follow("real");
  EXPECT_FALSE(p.start_move("real", "a", "b"));
  EXPECT_TRUE(p.end_move("real", "a", "b"));
}

TEST(Occupancy, EnteringBeforeTheOtherHasLeftIsAViolation) {
  Occupancy o;
  o.place("r1", "a");
  o.place("r2", "b");
  EXPECT_FALSE(o.start_move("r2", "b", "c"));  // r2 still holds b until the move ends
  auto v = o.start_move("r1", "a", "b");
  ASSERT_TRUE(v);
  EXPECT_NE(v->find("r1 moves into b"), std::string::npos);
  EXPECT_NE(v->find("r2"), std::string::npos);
  EXPECT_EQ(o.violations().size(), 1u);
}

TEST(Occupancy, SwappingThroughEachOtherIsAViolation) {
  Occupancy o;
  o.place("r1", "a");
  o.place("r2", "b");
  EXPECT_TRUE(o.start_move("r1", "a", "b"));  // b is r2's
  EXPECT_TRUE(o.start_move("r2", "b", "a"));
  EXPECT_EQ(o.violations().size(), 2u);
}

TEST(Occupancy, ParkedRobotsBlockTheirPlace) {
  Occupancy o;
  o.place("parked", "x");
  o.place("r1", "w");
  EXPECT_TRUE(o.start_move("r1", "w", "x"));
}

TEST(Occupancy, AbortedMoveLeavesTheRobotWhereItStarted) {
  Occupancy o;
  o.place("r1", "a");
  o.place("r2", "c");
  EXPECT_FALSE(o.start_move("r1", "a", "b"));
  o.abort_move("r1", "a", "b");
  EXPECT_EQ(o.held_by("r1"), std::set<std::string>{"a"});
  EXPECT_FALSE(o.start_move("r2", "c", "b"));  // b is free again
  EXPECT_TRUE(o.violations().empty());
}

TEST(Occupancy, RemarksWhenARobotActsWhereItIsNot) {
  Occupancy o;
  o.place("r1", "a");
  EXPECT_FALSE(o.check_at("r1", "a"));
  EXPECT_TRUE(o.check_at("r1", "b"));
  std::string note;
  EXPECT_FALSE(o.start_move("r1", "z", "b", &note));
  EXPECT_NE(note.find("was in a"), std::string::npos);
  o.end_move("r1", "z", "b");
  EXPECT_EQ(o.held_by("r1"), std::set<std::string>{"b"});  // a stray hold does not linger
}

TEST(Occupancy, RandomSequentialMovesNeverFlagWhenEachTargetIsFree) {
  // robots on a ring of places move one at a time into free places: never a violation; and a move into an
  // occupied place always is one (a brute-force occupancy map decides which)
  std::mt19937 gen(7);
  const int places = 12, robots = 5;
  Occupancy o;
  std::vector<int> at(robots);
  for (int r = 0; r < robots; ++r) {
    at[r] = r * 2;
    o.place("r" + std::to_string(r), "p" + std::to_string(at[r]));
  }
  std::size_t expected = 0;
  for (int step = 0; step < 2000; ++step) {
    int r = static_cast<int>(gen() % robots);
    int to = (at[r] + (gen() % 2 ? 1 : places - 1)) % places;
    bool taken = false;
    for (int q = 0; q < robots; ++q) taken |= q != r && at[q] == to;
    auto name = "r" + std::to_string(r);
    auto v = o.start_move(name, "p" + std::to_string(at[r]), "p" + std::to_string(to));
    EXPECT_EQ(v.has_value(), taken) << "step " << step;
    if (taken) {
      ++expected;
      o.abort_move(name, "p" + std::to_string(at[r]), "p" + std::to_string(to));
    } else {
      o.end_move(name, "p" + std::to_string(at[r]), "p" + std::to_string(to));
      at[r] = to;
    }
  }
  EXPECT_EQ(o.violations().size(), expected);
}

WorldNames names() {
  WorldNames w;
  w.robots = {"robot1", "robot2"};
  w.places = {"corridor1803", "corridor1805", "dock-a", "dock-b"};
  w.connections = {{"corridor1803", "corridor1805"}, {"dock-a", "dock-b"}};
  return w;
}

TEST(FailureFlags, RobotPlaceAndConnectionAreTellApartByTheWorld) {
  Options o;
  o.failures.push_back(parse_failure_flag(Failure::Kind::block, "robot1@30%"));
  o.failures.push_back(parse_failure_flag(Failure::Kind::block, "corridor1805-corridor1803@12.0"));
  o.failures.push_back(parse_failure_flag(Failure::Kind::block, "corridor1803@4"));
  o.failures.push_back(parse_failure_flag(Failure::Kind::block, "dock-a-dock-b@1"));  // dashes inside names
  o.failures.push_back(parse_failure_flag(Failure::Kind::breakdown, "robot2@20.5"));
  resolve_failures(o, names());
  EXPECT_EQ(o.failures[0].target, Failure::Target::robot);
  EXPECT_TRUE(o.failures[0].percent);
  EXPECT_DOUBLE_EQ(o.failures[0].at, 30);
  EXPECT_EQ(o.failures[1].target, Failure::Target::connection);
  EXPECT_EQ(o.failures[1].from, "corridor1805");
  EXPECT_EQ(o.failures[1].to, "corridor1803");
  EXPECT_DOUBLE_EQ(o.failures[1].at, 12.0);
  EXPECT_EQ(o.failures[2].target, Failure::Target::place);
  EXPECT_EQ(o.failures[2].place, "corridor1803");
  EXPECT_EQ(o.failures[3].target, Failure::Target::connection);
  EXPECT_EQ(o.failures[3].from, "dock-a");
  EXPECT_EQ(o.failures[3].to, "dock-b");
  EXPECT_EQ(o.failures[4].kind, Failure::Kind::breakdown);
  EXPECT_FALSE(o.failures[4].percent);
}

TEST(FailureFlags, BadFormsAreRefused) {
  for (const char* bad : {"robot1", "@30%", "robot1@", "robot1@-3", "robot1@abc", "robot1@101%"})
    EXPECT_THROW((void)parse_failure_flag(Failure::Kind::block, bad), OptionError) << bad;
  auto check = [](Failure::Kind k, const char* text) {
    Options o;
    o.failures.push_back(parse_failure_flag(k, text));
    resolve_failures(o, names());
  };
  EXPECT_THROW(check(Failure::Kind::block, "nowhere@3"), OptionError);
  EXPECT_THROW(check(Failure::Kind::block, "corridor1803@30%"), OptionError);    // percentages need a robot
  EXPECT_THROW(check(Failure::Kind::breakdown, "corridor1803@3"), OptionError);  // breakdowns need a robot
  Options o;
  o.robots = {"robot2"};
  o.failures.push_back(parse_failure_flag(Failure::Kind::block, "robot1@3"));
  EXPECT_THROW(resolve_failures(o, names()), OptionError);  // robot1 is not simulated
}

TEST(FailureFlags, Delays) {
  auto [r, s] = parse_delay_flag("robot1=2.5");
  EXPECT_EQ(r, "robot1");
  EXPECT_DOUBLE_EQ(s, 2.5);
  EXPECT_THROW((void)parse_delay_flag("robot1"), OptionError);
  EXPECT_THROW((void)parse_delay_flag("robot1=x"), OptionError);
}

std::string write_temp(const std::string& text) {
  std::random_device rd;
  auto path = ::testing::TempDir() + "fleetsim-scenario-" + std::to_string(rd()) + ".json";
  std::ofstream(path) << text;
  return path;
}

TEST(Scenario, ReadsEveryKey) {
  auto path = write_temp(R"({"$comment": "x", "speedup": 20, "noise": 0.1, "seed": 7, "robots": ["robot1"],
    "delays": {"robot1": 2.5}, "timeout_s": 30, "until_complete": true,
    "failures": [{"kind": "block", "robot": "robot1", "at_percent": 30},
                 {"kind": "block", "connection": ["corridor1803", "corridor1805"], "at_s": 12},
                 {"kind": "block", "place": "corridor1803", "at_s": 40},
                 {"kind": "break", "robot": "robot1", "at_s": 5}]})");
  Options o;
  load_scenario(path, o);
  std::remove(path.c_str());
  EXPECT_DOUBLE_EQ(o.speedup, 20);
  EXPECT_DOUBLE_EQ(o.noise, 0.1);
  EXPECT_EQ(o.seed, 7u);
  EXPECT_EQ(o.robots, std::vector<std::string>{"robot1"});
  EXPECT_DOUBLE_EQ(o.delays["robot1"], 2.5);
  EXPECT_DOUBLE_EQ(o.timeout_s, 30);
  EXPECT_TRUE(o.until_complete);
  ASSERT_EQ(o.failures.size(), 4u);
  EXPECT_EQ(o.failures[1].target, Failure::Target::connection);
  EXPECT_EQ(o.failures[2].target, Failure::Target::place);
  EXPECT_EQ(o.failures[3].kind, Failure::Kind::breakdown);
  resolve_failures(o, names());
}

TEST(Scenario, ErrorsNameThePath) {
  auto expect_error = [](const std::string& text, const std::string& where) {
    auto path = write_temp(text);
    Options o;
    try {
      load_scenario(path, o);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const OptionError& e) {
      EXPECT_NE(std::string(e.what()).find(where), std::string::npos) << e.what();
    }
    std::remove(path.c_str());
  };
  expect_error(R"({"speed": 2})", "speed: unknown field");
  expect_error(R"({"speedup": "fast"})", "speedup: must be a number");
  expect_error(R"({"failures": [{"kind": "block", "robot": "robot1"}]})",
               "failures[0]: give exactly one of at_percent");
  expect_error(R"({"failures": [{"kind": "melt", "robot": "robot1", "at_s": 1}]})", "failures[0].kind");
  expect_error(R"({"failures": [{"kind": "block", "place": "p", "at_percent": 3}]})", "failures[0].at_percent");
  expect_error(R"({"failures": [{"kind": "block", "robot": "r", "place": "p", "at_s": 3}]})", "exactly one of robot");
  expect_error(R"({"failures": [{"kind": "block", "connection": ["a"], "at_s": 3}]})", "failures[0].connection");
  expect_error(R"([1])", "a scenario is a JSON object");
  expect_error(R"({)", "not valid JSON");
}

}  // namespace
}  // namespace fleetsim
