// The robot protocol's contract around restarts (issue 14, item 3): the welcome lists each action in flight
// with its state, and a robot that restarts and says again that it started a started action is not refused.
#include "server/harness.hpp"

#include <gtest/gtest.h>

namespace fleetd::test {
namespace {

const std::string kIntersection = source_path("config/worlds/intersection.json");

json hello(api::WsClient& ws, const std::string& robot) {
  ws.send(json{{"type", "hello"}, {"robot", robot}, {"protocol", 1}}.dump());
  auto w = next_of(ws, "welcome");
  EXPECT_TRUE(w) << "no welcome for " << robot;
  return w ? *w : json{};
}

TEST(RobotContract, ARestartedRobotResumesFromTheWelcomeAndMayRepeatActionStarted) {
  TempDir dir;
  TestDaemon d(test_config(dir.file("f.db"), kIntersection));
  ScriptedRobot r2(d, "robot2", 1ms);  // (the plan may need robot2 out of the way)
  auto first = d.ws("/ws/robots/robot1");
  auto w0 = hello(*first, "robot1");
  EXPECT_TRUE(w0["actions"].empty()) << w0.dump();
  auto c = d.client();
  ASSERT_EQ(c.post("/api/v1/missions", R"({"id":"g1","type":"goto","robot":"robot1","place":"corridor401"})").status,
            201);
  auto action = next_of(*first, "action", 30s);
  ASSERT_TRUE(action);
  const auto id = (*action)["id"].get<std::string>();

  // the session drops before the robot says anything: a new session's welcome lists it as released
  first->close();
  auto second = d.ws("/ws/robots/robot1");
  auto w1 = hello(*second, "robot1");
  ASSERT_EQ(w1["actions"].size(), 1u) << w1.dump();
  EXPECT_EQ(w1["actions"][0]["id"], id);
  EXPECT_EQ(w1["actions"][0]["state"], "released");
  EXPECT_EQ(w1["actions"][0]["action"], (*action)["action"]);
  second->send(json{{"type", "action_started"}, {"action_id", id}}.dump());

  // it restarts after starting: the welcome says started; saying so again is accepted
  second->close();
  auto third = d.ws("/ws/robots/robot1");
  auto w2 = hello(*third, "robot1");
  ASSERT_EQ(w2["actions"].size(), 1u) << w2.dump();
  EXPECT_EQ(w2["actions"][0]["state"], "started");
  third->send(json{{"type", "action_started"}, {"action_id", id}}.dump());
  // a report fleetd must refuse, sent after it: the first error to come back is about that one
  third->send(json{{"type", "action_started"}, {"action_id", "no-such-action"}}.dump());
  auto err = next_of(*third, "error");
  ASSERT_TRUE(err);
  EXPECT_EQ((*err)["code"], "unknown_action") << err->dump();
  EXPECT_EQ(body(c.get("/api/v1/robots/robot1"))["current_action"]["state"], "started");

  // and it finishes the action as usual
  third->send(json{{"type", "action_completed"}, {"action_id", id}}.dump());
  ASSERT_TRUE(wait_until([&] {
    auto plan = body(c.get("/api/v1/plans/current"));
    for (const auto& a : plan_actions(plan, "robot1"))
      if (a["state"] == "completed") return true;
    return false;
  }));
}

}  // namespace
}  // namespace fleetd::test
