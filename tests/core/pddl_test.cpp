// PDDL text: the paper's plan lines both ways (exact to the millisecond), parse errors that name the line,
// and PDDL2.1 files that are balanced, declare what they use, and cover the sub-map they are for.
#include <fleetd/core/generators.hpp>
#include <fleetd/core/paper_cases.hpp>
#include <fleetd/core/pddl.hpp>
#include <fleetd/core/planner.hpp>
#include <fleetd/core/validator.hpp>

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <vector>

namespace fleetd::core {
namespace {

// ---------------------------------------------------------------- a tiny s-expression reader for the checks

struct Sx {
  std::string atom;  // empty for a list
  std::vector<Sx> items;
  [[nodiscard]] bool list() const { return atom.empty(); }
  [[nodiscard]] const std::string& head() const {
    static const std::string none;
    return items.empty() || !items.front().list() ? (items.empty() ? none : items.front().atom) : none;
  }
};

/// Parses PDDL text (';' comments) into one list of top-level forms; fails the test on unbalanced parens.
Sx read_sx(const std::string& text) {
  Sx root;
  std::vector<Sx*> stack{&root};
  std::string tok;
  auto flush = [&] {
    if (!tok.empty()) stack.back()->items.push_back({tok, {}});
    tok.clear();
  };
  for (std::size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (c == ';') {
      flush();
      while (i < text.size() && text[i] != '\n') ++i;
    } else if (c == '(') {
      flush();
      stack.back()->items.push_back({});
      stack.push_back(&stack.back()->items.back());
    } else if (c == ')') {
      flush();
      EXPECT_GT(stack.size(), 1u) << "unbalanced ')' at offset " << i;
      if (stack.size() > 1) stack.pop_back();
    } else if (std::isspace(static_cast<unsigned char>(c))) {
      flush();
    } else {
      tok += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    }
  }
  flush();
  EXPECT_EQ(stack.size(), 1u) << "unbalanced '(': " << stack.size() - 1 << " left open";
  return root;
}

/// Does an atom occur anywhere outside comments (e.g. `forall`, which POPF does not take)?
bool uses_atom(const Sx& s, const std::string& atom) {
  if (!s.list()) return s.atom == atom;
  return std::any_of(s.items.begin(), s.items.end(), [&](const Sx& i) { return uses_atom(i, atom); });
}

const Sx* section(const Sx& define, const std::string& key) {
  for (const auto& it : define.items)
    if (it.list() && it.head() == key) return &it;
  return nullptr;
}

struct Domain {
  std::set<std::string> actions, predicates, functions;
};

Domain read_domain(const std::string& text) {
  Sx root = read_sx(text);
  EXPECT_EQ(root.items.size(), 1u);
  Domain d;
  if (root.items.empty()) return d;
  const Sx& def = root.items.front();
  EXPECT_EQ(def.head(), "define");
  for (const auto& it : def.items) {
    if (!it.list()) continue;
    if (it.head() == ":durative-action" || it.head() == ":action") d.actions.insert(it.items.at(1).atom);
    if (it.head() == ":predicates")
      for (std::size_t k = 1; k < it.items.size(); ++k) d.predicates.insert(it.items[k].head());
    if (it.head() == ":functions")
      for (std::size_t k = 1; k < it.items.size(); ++k)
        if (it.items[k].list()) d.functions.insert(it.items[k].head());
  }
  return d;
}

struct Problem {
  std::map<std::string, std::string> objects;  // name -> type
  std::vector<Sx> init;
  std::vector<std::pair<Millis, Sx>> timed;  // timed initial literals (at t fact), fact maybe (not ...)
  std::vector<Sx> goals;
  std::size_t count(const std::string& type) const {
    return static_cast<std::size_t>(
        std::count_if(objects.begin(), objects.end(), [&](const auto& kv) { return kv.second == type; }));
  }
  bool has_goal(const std::string& g) const {
    return std::any_of(goals.begin(), goals.end(), [&](const Sx& s) { return render(s) == g; });
  }
  bool has_init(const std::string& f) const {
    return std::any_of(init.begin(), init.end(), [&](const Sx& s) { return render(s) == f; });
  }
  static std::string render(const Sx& s) {
    if (!s.list()) return s.atom;
    std::string out = "(";
    for (std::size_t i = 0; i < s.items.size(); ++i) out += (i ? " " : "") + render(s.items[i]);
    return out + ")";
  }
};

/// Reads a problem and checks that every atom in :init and :goal is declared, and that every fact or fluent
/// names a predicate or function of `domain`.
Problem read_problem(const std::string& text, const Domain& domain) {
  Sx root = read_sx(text);
  Problem p;
  EXPECT_EQ(root.items.size(), 1u);
  if (root.items.empty()) return p;
  const Sx& def = root.items.front();
  if (const Sx* objs = section(def, ":objects")) {
    std::vector<std::string> pending;
    for (std::size_t k = 1; k < objs->items.size(); ++k) {
      const auto& a = objs->items[k].atom;
      if (a == "-") {
        const auto& type = objs->items.at(++k).atom;
        for (const auto& n : pending) EXPECT_TRUE(p.objects.emplace(n, type).second) << n << " declared twice";
        pending.clear();
      } else {
        pending.push_back(a);
      }
    }
    EXPECT_TRUE(pending.empty()) << "objects without a type";
  }
  auto check_atom = [&](const Sx& fact) {
    const Sx* f = &fact;
    if (f->head() == "=") {
      EXPECT_EQ(f->items.size(), 3u);
      f = &f->items.at(1);
      EXPECT_TRUE(domain.functions.count(f->head())) << "unknown function " << Problem::render(*f);
    } else {
      EXPECT_TRUE(domain.predicates.count(f->head())) << "unknown predicate " << Problem::render(*f);
    }
    for (std::size_t k = 1; k < f->items.size(); ++k)
      EXPECT_TRUE(p.objects.count(f->items[k].atom))
          << "undeclared " << f->items[k].atom << " in " << Problem::render(fact);
  };
  if (const Sx* init = section(def, ":init"))
    for (std::size_t k = 1; k < init->items.size(); ++k) {
      const Sx& f = init->items[k];
      if (f.head() == "at" && f.items.size() == 3 && !f.items[1].list()) {  // (at 3.340 (free corridor401))
        const Sx& lit = f.items[2].head() == "not" ? f.items[2].items.at(1) : f.items[2];
        p.timed.emplace_back(static_cast<Millis>(std::llround(std::stod(f.items[1].atom) * 1000)), f.items[2]);
        check_atom(lit);
        continue;
      }
      p.init.push_back(f);
      check_atom(f);
    }
  if (const Sx* goal = section(def, ":goal")) {
    const Sx& g = goal->items.at(1);
    EXPECT_EQ(g.head(), "and");
    for (std::size_t k = 1; k < g.items.size(); ++k) {
      p.goals.push_back(g.items[k]);
      check_atom(g.items[k]);
    }
  }
  return p;
}

// ---------------------------------------------------------------- a small world with the paper's names

// area12: corridor1202 - corridor1203 ; area18: corridor1802 - corridor1803 - corridor1805 (line)
// area20: corridor2001 (water), area21: corridor2101 ; area3: corridor305 (charger1), corridor304
// area6: corridor604 (coffee), and an elevator leaf lift1 in area6 that needs class "elevator".
WorldSpec small_world() {
  WorldSpec s;
  s.name = "small";
  auto stem = [&](const std::string& n) { s.places.push_back({n, "area", {0, 0}, "", "", false}); };
  auto leaf = [&](const std::string& n, const std::string& in) {
    s.places.push_back({n, "corridor", {0, 0}, in, "", false});
  };
  for (auto n : {"area3", "area6", "area12", "area18", "area20", "area21"}) stem(n);
  leaf("corridor304", "area3");
  leaf("corridor305", "area3");
  leaf("corridor604", "area6");
  s.places.push_back({"lift1", "elevator", {0, 0}, "area6", "elevator", false});
  leaf("corridor1202", "area12");
  leaf("corridor1203", "area12");
  leaf("corridor1802", "area18");
  leaf("corridor1803", "area18");
  leaf("corridor1805", "area18");
  leaf("corridor2001", "area20");
  leaf("corridor2101", "area21");
  auto con = [&](const char* a, const char* b) { s.connections.push_back({a, b, 3.34, false}); };
  con("corridor304", "corridor305");
  con("corridor305", "corridor604");
  con("corridor604", "lift1");
  con("corridor604", "corridor1202");
  con("corridor1202", "corridor1203");
  con("corridor1203", "corridor1802");
  con("corridor1802", "corridor1803");
  con("corridor1803", "corridor1805");
  con("corridor1805", "corridor2001");
  con("corridor2001", "corridor2101");
  s.robots.push_back({"robot1", 1.0, {}, {"box", "charger", "elevator"}, {}, "corridor1802", RobotStatus::idle});
  s.robots.push_back({"robot2", 1.0, {}, {"box"}, {}, "corridor304", RobotStatus::idle});
  s.robots.push_back({"robot3", 1.0, {}, {"box"}, {}, "corridor2001", RobotStatus::idle});
  s.objects.push_back({"water", "box", "corridor2001", "", {}});
  s.objects.push_back({"coffee", "box", "corridor604", "", {}});
  s.objects.push_back({"charger1", "charger", "corridor305", "", {"corridor305", "corridor304"}});
  return s;
}

class PddlTest : public ::testing::Test {
 protected:
  PddlTest() : w(small_world()) {}
  PlaceId P(const char* n) const { return *w.find_place(n); }
  RobotId R(const char* n) const { return *w.find_robot(n); }
  ObjectId O(const char* n) const { return *w.find_object(n); }
  Action make(ActionType t, const char* r, const char* from, const char* place, const char* object, Millis start,
              Millis dur, std::int32_t mission = -1) const {
    Action a;
    if (r) a.robot = R(r);
    a.type = t;
    if (from) a.from = P(from);
    if (place) a.place = P(place);
    if (object) a.object = O(object);
    a.start = start;
    a.duration = dur;
    a.mission = mission;
    return a;
  }
  World w;
};

MissionSpec delivery(std::string id, std::string object, std::string target) {
  MissionSpec m;
  m.id = std::move(id);
  m.object = std::move(object);
  m.target = std::move(target);
  return m;
}

// ---------------------------------------------------------------- plan text

TEST_F(PddlTest, WritesThePapersLineFormat) {
  std::vector<Action> plan = {
      make(ActionType::pick_up, "robot3", nullptr, "corridor2001", "water", 10'023, 10'000, 0),
      make(ActionType::goto_place, "robot1", "corridor1802", "corridor1803", nullptr, 0, 3'340),
      make(ActionType::complete, "robot3", nullptr, "corridor2101", "water", 106'866, 1, 0),
      make(ActionType::drop_off, "robot1", nullptr, "corridor1202", "coffee", 53'432, 10'000),
      make(ActionType::charge, "robot1", nullptr, "corridor305", "charger1", 70'000, 20'000),
  };
  EXPECT_EQ(plan_to_text(w, plan),
            "0.000: (goto_place robot1 corridor1802 corridor1803) [3.340]\n"
            "10.023: (pick_up robot3 corridor2001 water) [10.000]\n"
            "53.432: (drop_off robot1 corridor1202 coffee) [10.000]\n"
            "70.000: (charge robot1 corridor305 charger1) [20.000]\n"
            "106.866: (delivery_complete corridor2101 water) [0.001]\n");
}

TEST_F(PddlTest, WritesEveryOtherActionName) {
  std::vector<Action> plan = {
      make(ActionType::surveil, "robot1", nullptr, "corridor1803", nullptr, 0, 60'000),
      make(ActionType::meet, "robot2", nullptr, "corridor304", nullptr, 0, 5'000),
      make(ActionType::guide, "robot2", nullptr, "corridor305", nullptr, 8'340, 1'000),
      make(ActionType::visit, "robot3", nullptr, "corridor2001", nullptr, 1, 0),
      make(ActionType::complete, "robot3", nullptr, "corridor2001", nullptr, 2, 1),
      make(ActionType::move, "robot1", "area18", "area12", nullptr, 100'000, 10'020),
      make(ActionType::move_same, "robot2", "area3", "area6", nullptr, 100'000, 10'020),
      make(ActionType::take, "robot3", nullptr, "area20", "water", 100'000, 0),
      make(ActionType::give, "robot3", nullptr, "area21", "water", 110'020, 0),
  };
  EXPECT_EQ(plan_to_text(w, plan),
            "0.000: (surveil robot1 corridor1803) [60.000]\n"
            "0.000: (meet robot2 corridor304) [5.000]\n"
            "0.001: (visit robot3 corridor2001) [0.000]\n"
            "0.002: (mission_complete robot3 corridor2001) [0.001]\n"
            "8.340: (guide robot2 corridor305) [1.000]\n"
            "100.000: (move robot1 area18 area12) [10.020]\n"
            "100.000: (move_same robot2 area3 area6) [10.020]\n"
            "100.000: (take robot3 water area20) [0.000]\n"
            "110.020: (give robot3 water area21) [0.000]\n");
}

TEST_F(PddlTest, SortsByStartThenRobotThenOriginalOrder) {
  std::vector<Action> plan = {
      make(ActionType::visit, "robot2", nullptr, "corridor304", nullptr, 5, 1),
      make(ActionType::visit, "robot1", nullptr, "corridor1802", nullptr, 5, 1),
      make(ActionType::surveil, "robot1", nullptr, "corridor1802", nullptr, 5, 1),
      make(ActionType::visit, "robot3", nullptr, "corridor2001", nullptr, 0, 1),
  };
  EXPECT_EQ(plan_to_text(w, plan),
            "0.000: (visit robot3 corridor2001) [0.001]\n"
            "0.005: (visit robot1 corridor1802) [0.001]\n"
            "0.005: (surveil robot1 corridor1802) [0.001]\n"
            "0.005: (visit robot2 corridor304) [0.001]\n");
}

TEST_F(PddlTest, TextRoundTripsExactlyToTheMillisecond) {
  std::vector<MissionSpec> missions = {delivery("d-water", "water", "corridor2101"),
                                       delivery("d-coffee", "coffee", "corridor1202")};
  MissionSpec c;
  c.id = "c";
  c.type = MissionType::charging;
  c.robot = "robot2";
  c.duration_ms = 20'000;
  missions.push_back(c);
  std::vector<Action> plan = {
      make(ActionType::goto_place, "robot1", "corridor1802", "corridor1803", nullptr, 0, 3'340),
      make(ActionType::goto_place, "robot2", "corridor304", "corridor305", nullptr, 0, 3'340),
      make(ActionType::pick_up, "robot3", nullptr, "corridor2001", "water", 1, 10'000, 0),
      make(ActionType::goto_place, "robot3", "corridor2001", "corridor2101", nullptr, 10'001, 3'339),
      make(ActionType::drop_off, "robot3", nullptr, "corridor2101", "water", 13'340, 9'999, 0),
      make(ActionType::charge, "robot2", nullptr, "corridor305", "charger1", 3'341, 20'000, 2),
      make(ActionType::complete, "robot3", nullptr, "corridor2101", "water", 23'339, 1, 0),
      make(ActionType::move, "robot1", "area18", "area12", nullptr, 123'456'789, 10'020),
      make(ActionType::take, "robot1", nullptr, "area6", "coffee", 123'466'809, 7, 1),
  };
  const auto text = plan_to_text(w, plan);
  const auto back = plan_from_text(w, missions, text);
  auto sorted = plan;
  std::stable_sort(sorted.begin(), sorted.end(), [](const Action& a, const Action& b) {
    return std::tie(a.start, a.robot.v) < std::tie(b.start, b.robot.v);
  });
  ASSERT_EQ(back.size(), sorted.size());
  for (std::size_t i = 0; i < back.size(); ++i) EXPECT_EQ(back[i], sorted[i]) << "line " << i + 1 << ": " << text;
  EXPECT_EQ(plan_to_text(w, back), text);
}

TEST_F(PddlTest, ParsesThePapersListing9) {
  const std::string listing9 =
      "\n"
      "0.000: (goto_place robot1 corridor1802 corridor1803) [3.340]\n"
      "3.341: (goto_place robot1 corridor1803 corridor1805) [3.340]\n"
      "; ... the paper elides the middle of the plan\n"
      "40.092: (pick_up robot1 corridor604 coffee) [10.000]\n"
      "53.432: (drop_off robot1 corridor1202 coffee) [10.000]\n"
      "63.433: (delivery_complete corridor1202 coffee) [0.001]\n";
  std::vector<MissionSpec> missions = {delivery("water", "water", "corridor2101"),
                                       delivery("coffee", "coffee", "corridor1202")};
  const auto a = plan_from_text(w, missions, listing9);
  ASSERT_EQ(a.size(), 5u);
  EXPECT_EQ(a[1].start, 3'341);
  EXPECT_EQ(a[1].duration, 3'340);
  EXPECT_EQ(a[1].from, P("corridor1803"));
  EXPECT_EQ(a[1].place, P("corridor1805"));
  EXPECT_EQ(a[1].mission, -1);
  EXPECT_EQ(a[2].type, ActionType::pick_up);
  EXPECT_EQ(a[2].object, O("coffee"));
  EXPECT_EQ(a[2].mission, 1);
  EXPECT_EQ(a[4].type, ActionType::complete);
  EXPECT_EQ(a[4].start, 63'433);
  EXPECT_EQ(a[4].duration, 1);
  EXPECT_EQ(a[4].robot, R("robot1")) << "the delivery_complete line's robot is the one that dropped it off";
  EXPECT_EQ(a[4].mission, 1);
}

TEST_F(PddlTest, ParsesPlannerOutputCaseInsensitivelyAndMapsDomainHelpers) {
  const std::string popf =
      "; Plan found with metric 20.010\n"
      "0.000: (GOTO_PLACE ROBOT1 CORRIDOR1802 CORRIDOR1803)  [3.340]  ; comment after\n"
      "   \n"
      "0.000: (goto_place_with_elevator robot2 corridor604 lift1) [3.340]\n"
      "3.341: (pick_up_beside robot2 corridor304 charger1) [10.000]\n"
      "13.342: (delivered_in water corridor2101 area21) [0.001]\n"
      "13.5: (visit robot3 corridor2001) [0.1]\n";
  const auto a = plan_from_text(w, {}, popf);
  ASSERT_EQ(a.size(), 4u);  // the delivered_in helper line is skipped
  EXPECT_EQ(a[0].robot, R("robot1"));
  EXPECT_EQ(a[0].place, P("corridor1803"));
  EXPECT_EQ(a[1].type, ActionType::goto_place);
  EXPECT_EQ(a[1].place, P("lift1"));
  EXPECT_EQ(a[2].type, ActionType::pick_up);
  EXPECT_EQ(a[3].start, 13'500);
  EXPECT_EQ(a[3].duration, 100);
}

TEST_F(PddlTest, RecoversMissionIndicesForEveryKindOfMission) {
  MissionSpec s{"s", MissionType::surveillance, "", 0, "", "", "", "", "area18", 60'000, {}, 1};
  MissionSpec g{"g", MissionType::guidance, "", 0, "", "", "corridor304", "corridor305", "", 0, {}, 1};
  MissionSpec p{"p", MissionType::patrol, "robot3", 0, "", "", "", "", "", 0, {"corridor2001", "corridor2101"}, 1};
  MissionSpec go{"go", MissionType::go_to, "robot1", 0, "", "", "", "", "corridor1805", 0, {}, 1};
  MissionSpec c{"c", MissionType::charging, "robot2", 0, "", "", "", "", "", 20'000, {}, 1};
  std::vector<MissionSpec> missions = {s, g, p, go, c};
  const auto a = plan_from_text(w, missions,
                                "0.000: (surveil robot1 corridor1803) [60.000]\n"
                                "0.000: (meet robot2 corridor304) [5.000]\n"
                                "5.000: (goto_place robot2 corridor304 corridor305) [3.340]\n"
                                "8.340: (guide robot2 corridor305) [1.000]\n"
                                "9.340: (charge robot2 corridor305 charger1) [20.000]\n"
                                "0.000: (visit robot3 corridor2101) [0.001]\n"
                                "60.000: (visit robot1 corridor1805) [0.001]\n"
                                "60.001: (mission_complete robot1 corridor1805) [0.001]\n");
  ASSERT_EQ(a.size(), 8u);
  EXPECT_EQ(a[0].mission, 0);  // surveil inside area18
  EXPECT_EQ(a[1].mission, 1);  // meet at guidance.from
  EXPECT_EQ(a[2].mission, -1);
  EXPECT_EQ(a[3].mission, 1);  // guide at guidance.to
  EXPECT_EQ(a[4].mission, 4);  // charging for robot2
  EXPECT_EQ(a[5].mission, 2);  // patrol place of robot3
  EXPECT_EQ(a[6].mission, 3);  // goto robot1
  EXPECT_EQ(a[7].mission, 3);  // the marker follows the robot's mission
}

struct BadLine {
  std::string text;
  std::size_t line;
  std::string says;
};

TEST_F(PddlTest, ParseErrorsNameTheLine) {
  const std::string ok = "0.000: (goto_place robot1 corridor1802 corridor1803) [3.340]\n";
  const std::vector<BadLine> cases = {
      {ok + "\n3.340: (teleport robot1 corridor1803 corridor1805) [3.340]\n", 3, "unknown action 'teleport'"},
      {ok + "3.340: (goto_place robot9 corridor1803 corridor1805) [3.340]\n", 2, "unknown robot 'robot9'"},
      {ok + "; c\n3.340: (goto_place robot1 corridor1803 corridor9) [3.340]\n", 3, "unknown place 'corridor9'"},
      {"1.000: (pick_up robot3 corridor2001 tea) [10.000]\n", 1, "unknown object 'tea'"},
      {ok + "3.3.4: (goto_place robot1 corridor1803 corridor1805) [3.340]\n", 2, "bad start time '3.3.4'"},
      {ok + "-1.000: (goto_place robot1 corridor1803 corridor1805) [3.340]\n", 2, "bad start time"},
      {ok + "3.340: (goto_place robot1 corridor1803 corridor1805) [3.3401]\n", 2, "bad duration '3.3401'"},
      {ok + "3.340: (goto_place robot1 corridor1803 corridor1805) [abc]\n", 2, "bad duration 'abc'"},
      {ok + "3.340: goto_place robot1 corridor1803 corridor1805) [3.340]\n", 2, "missing '('"},
      {ok + "3.340: (goto_place robot1 corridor1803 corridor1805 [3.340]\n", 2, "missing ')'"},
      {ok + "3.340: (goto_place robot1 corridor1803 corridor1805)\n", 2, "missing '[duration]'"},
      {ok + "3.340: (goto_place robot1 corridor1803 corridor1805) [3.340\n", 2, "missing ']'"},
      {ok + "(goto_place robot1 corridor1803 corridor1805) [3.340]\n", 2, "expected 'start:"},
      {ok + "3.340: (goto_place robot1 corridor1803) [3.340]\n", 2, "takes 3 arguments, got 2"},
      {ok + "3.340: (goto_place robot1 corridor1803 corridor1805) [3.340] extra\n", 2, "unexpected text"},
  };
  for (const auto& c : cases) {
    try {
      (void)plan_from_text(w, {}, c.text);
      ADD_FAILURE() << "no error for: " << c.text;
    } catch (const PlanParseError& e) {
      EXPECT_EQ(e.line(), c.line) << e.what();
      EXPECT_NE(std::string(e.what()).find(c.says), std::string::npos) << e.what() << " lacks " << c.says;
      EXPECT_EQ(std::string(e.what()).rfind("line " + std::to_string(c.line) + ": ", 0), 0u) << e.what();
    }
  }
}

TEST_F(PddlTest, AnEmptyOrCommentOnlyTextIsAnEmptyPlan) {
  EXPECT_TRUE(plan_from_text(w, {}, "").empty());
  EXPECT_TRUE(plan_from_text(w, {}, "\n; nothing\n   \n").empty());
}

TEST_F(PddlTest, WritingAnActionWithoutItsPlaceIsMisuse) {
  Action a;
  a.robot = R("robot1");
  a.type = ActionType::visit;
  EXPECT_THROW((void)plan_to_text(w, {a}), std::invalid_argument);
}

// ---------------------------------------------------------------- PDDL files

TEST_F(PddlTest, CoarseProblemIsOverStemsWithTheListingsActions) {
  std::vector<MissionSpec> missions = {delivery("d1", "water", "corridor2101"), delivery("d2", "coffee", "area12")};
  const auto pp = coarse_pddl(w, missions);
  EXPECT_EQ(pp.name, "coarse");
  const auto dom = read_domain(pp.domain);
  for (auto a : {"move", "move_same", "take", "give", "delivery_complete"}) EXPECT_TRUE(dom.actions.count(a)) << a;
  EXPECT_FALSE(dom.actions.count("goto_place"));
  EXPECT_FALSE(uses_atom(read_sx(pp.domain), "forall"));
  const auto prob = read_problem(pp.problem, dom);
  EXPECT_EQ(prob.count("place"), w.stems().size());
  EXPECT_EQ(prob.count("robot"), 3u);
  EXPECT_EQ(prob.count("item"), 3u);
  EXPECT_TRUE(prob.has_goal("(delivered water area21)"));
  EXPECT_TRUE(prob.has_goal("(delivered coffee area12)"));
  EXPECT_TRUE(prob.has_init("(located_at robot1 area18)"));
  EXPECT_TRUE(prob.has_init("(inside_of water area20)"));
  EXPECT_TRUE(prob.has_init("(connected area18 area12)"));
  EXPECT_TRUE(prob.has_init("(connected area12 area18)"));
  EXPECT_TRUE(prob.has_init("(= (occupants area3) 1)"));
  EXPECT_TRUE(prob.has_init("(= (occupants area12) 0)"));
}

TEST_F(PddlTest, FineProblemPerGroupCoversItsSubMapOnly) {
  std::vector<MissionSpec> missions = {delivery("d1", "water", "corridor2101"),
                                       delivery("d2", "coffee", "corridor1202")};
  Plan plan;
  plan.groups = {{R("robot3")}, {R("robot1"), R("robot2")}};
  plan.assignment = {2, 0};
  auto mv = [&](const char* r, const char* a, const char* b, std::int32_t m) {
    return make(ActionType::move, r, a, b, nullptr, 0, 10'020, m);
  };
  plan.coarse = {mv("robot3", "area20", "area21", 0), mv("robot1", "area18", "area12", 1),
                 mv("robot1", "area12", "area6", 1), mv("robot2", "area3", "area6", -1)};
  const auto fine = fine_pddl(w, missions, plan);
  ASSERT_EQ(fine.size(), 2u);
  EXPECT_EQ(fine[0].name, "fine-group-1");
  EXPECT_EQ(fine[1].name, "fine-group-2");

  const auto d0 = read_domain(fine[0].domain);
  for (auto a : {"goto_place", "pick_up", "drop_off", "charge", "delivery_complete"})
    EXPECT_TRUE(d0.actions.count(a)) << a;
  for (auto banned : {"forall", "imply", "not_occupied", "is_different", "or", "exists"})
    EXPECT_FALSE(uses_atom(read_sx(fine[0].domain), banned)) << banned;
  EXPECT_TRUE(uses_atom(read_sx(fine[0].domain), "free"));

  const auto g1 = read_problem(fine[0].problem, d0);
  EXPECT_EQ(g1.count("place"), w.submap({P("area20"), P("area21")}).size());
  EXPECT_EQ(g1.count("robot"), 1u);
  EXPECT_TRUE(g1.has_goal("(delivered water corridor2101)"));
  EXPECT_FALSE(g1.has_goal("(delivered coffee corridor1202)"));
  EXPECT_TRUE(g1.has_init("(inside_of water corridor2001)"));
  EXPECT_TRUE(g1.has_init("(free corridor2101)"));
  EXPECT_FALSE(g1.has_init("(free corridor2001)")) << "robot3 stands there";
  EXPECT_TRUE(g1.has_init("(= (distance corridor2001 corridor2101) 3.340)"));
  EXPECT_TRUE(g1.has_init("(= (distance corridor2101 corridor2001) 3.340)"));

  // group 2 uses area18, area12, area6 and area3: the lift needs an elevator, so its domain has the derived move
  const auto d1 = read_domain(fine[1].domain);
  EXPECT_TRUE(d1.actions.count("goto_place_with_elevator"));
  const auto g2 = read_problem(fine[1].problem, d1);
  const auto sub = w.submap({P("area18"), P("area12"), P("area6"), P("area3")});
  EXPECT_EQ(g2.count("place"), sub.size());
  EXPECT_EQ(g2.count("robot"), 2u);
  EXPECT_TRUE(g2.has_goal("(delivered coffee corridor1202)"));
  EXPECT_TRUE(g2.has_init("(requires_elevator lift1)"));
  EXPECT_TRUE(g2.has_init("(can_use_elevator robot1)"));
  EXPECT_TRUE(g2.has_init("(can_enter robot1 lift1)"));
  EXPECT_FALSE(g2.has_init("(can_go_through robot1 lift1)")) << "plain goto_place must not enter the lift";
  EXPECT_FALSE(g2.has_init("(can_use_elevator robot2)"));
  EXPECT_TRUE(g2.has_init("(at_home charger1)"));
  EXPECT_TRUE(g2.has_init("(used_from charger1 corridor304)"));
  EXPECT_TRUE(g2.has_init("(can_use robot1 charger1)"));
  EXPECT_FALSE(g2.has_init("(portable charger1)"));
  EXPECT_FALSE(g2.has_init("(free corridor304)"));
  EXPECT_TRUE(g2.has_init("(free corridor305)"));
}

TEST_F(PddlTest, BlockedConnectionsAreLeftOutOfTheProblem) {
  auto spec = small_world();
  for (auto& c : spec.connections)
    if (c.from == "corridor2001" && c.to == "corridor2101") c.blocked = true;
  World bw(spec);
  const auto pp = flat_pddl(bw, {delivery("d1", "coffee", "corridor1202")});
  const auto prob = read_problem(pp.problem, read_domain(pp.domain));
  EXPECT_FALSE(prob.has_init("(connected corridor2001 corridor2101)"));
  EXPECT_TRUE(prob.has_init("(connected corridor1805 corridor2001)"));
}

TEST_F(PddlTest, GoalsForEveryMissionTypeAndStemTargets) {
  MissionSpec s{"s", MissionType::surveillance, "", 0, "", "", "", "", "area18", 60'000, {}, 1};
  MissionSpec g{"g", MissionType::guidance, "", 0, "", "", "corridor304", "corridor305", "", 0, {}, 1};
  MissionSpec p{"p", MissionType::patrol, "robot3", 0, "", "", "", "", "", 0, {"corridor2001", "corridor2101"}, 2};
  MissionSpec go{"go", MissionType::go_to, "robot1", 0, "", "", "", "", "corridor1805", 0, {}, 1};
  MissionSpec c{"c", MissionType::charging, "robot1", 0, "", "", "", "", "", 20'000, {}, 1};
  MissionSpec d = delivery("d", "water", "area21");
  const auto pp = flat_pddl(w, {s, g, p, go, c, d});
  EXPECT_EQ(pp.name, "flat");
  const auto dom = read_domain(pp.domain);
  const auto prob = read_problem(pp.problem, dom);
  EXPECT_EQ(prob.count("place"), w.leaves().size());
  EXPECT_EQ(prob.count("robot"), 3u);
  for (auto goal :
       {"(surveilled area18)", "(met corridor304)", "(guided corridor305)", "(visited corridor2001)",
        "(visited corridor2101)", "(located_at robot1 corridor1805)", "(charged robot1)", "(delivered water area21)"})
    EXPECT_TRUE(prob.has_goal(goal)) << goal << "\n" << pp.problem;
  EXPECT_TRUE(prob.has_init("(part_of corridor1803 area18)"));
  EXPECT_TRUE(prob.has_init("(part_of corridor2101 area21)"));
  EXPECT_TRUE(prob.has_init("(= (surveil-time corridor1803) 60.000)"));
  EXPECT_TRUE(prob.has_init("(= (charge-time robot1) 20.000)"));
  EXPECT_EQ(prob.count("area"), 2u);
  for (auto a : {"surveil", "meet", "guide", "visit", "delivered_in", "surveilled_in", "located_in"})
    EXPECT_TRUE(dom.actions.count(a)) << a;
}

TEST(PddlPaper, FlatAndCoarseProblemsOfThePaperWorldHaveItsPlaceCounts) {
  World w(paper_world());
  std::vector<MissionSpec> missions = {delivery("water", "water", "corridor2101"),
                                       delivery("drink", "drink", "corridor2403"),
                                       delivery("coffee", "coffee", "corridor1202")};
  const auto flat = flat_pddl(w, missions);
  const auto fd = read_domain(flat.domain);
  const auto fp = read_problem(flat.problem, fd);
  EXPECT_EQ(fp.count("place"), 180u);
  EXPECT_TRUE(fp.has_goal("(delivered coffee corridor1202)"));
  const auto coarse = coarse_pddl(w, missions);
  const auto cp = read_problem(coarse.problem, read_domain(coarse.domain));
  EXPECT_EQ(cp.count("place"), 36u);
  EXPECT_TRUE(cp.has_goal("(delivered water area21)"));
  EXPECT_TRUE(cp.has_goal("(delivered drink area24)"));
}

// The paper's Case 2 instance 1 planned by the hierarchical planner: its text reads back to the same
// timetable (every field but the mission tags of moves), which the validator still accepts, and it gives
// one fine problem per group, each over exactly that group's sub-map.
TEST(PddlPaper, APlannedDeliveryRoundTripsThroughTextAndStillValidates) {
  World w(paper_world());
  std::vector<MissionSpec> missions = {delivery("water", "water", "corridor2101"),
                                       delivery("drink", "drink", "corridor2403"),
                                       delivery("coffee", "coffee", "corridor1202")};
  PlanRequest request;
  request.world = &w;
  request.missions = missions;
  InlineExecutor inline_executor;
  Plan plan = make_planner("hierarchical")->solve(request, inline_executor);
  ASSERT_EQ(plan.status, PlanStatus::complete);
  ASSERT_FALSE(plan.actions.empty());

  const auto text = plan_to_text(w, plan.actions);
  Plan back = plan;
  back.actions = plan_from_text(w, missions, text);
  ASSERT_EQ(back.actions.size(), plan.actions.size());
  EXPECT_EQ(plan_to_text(w, back.actions), text);
  for (std::size_t i = 0; i < back.actions.size(); ++i) {
    auto a = back.actions[i], b = plan.actions[i];
    if (a.type == ActionType::goto_place) a.mission = b.mission = -1;
    EXPECT_EQ(a, b) << "action " << i;
  }
  const auto verdict = validate(w, missions, back);
  EXPECT_TRUE(verdict.ok()) << verdict.violation->rule << ": " << verdict.violation->message;

  const auto fine = fine_pddl(w, missions, plan);
  ASSERT_EQ(fine.size(), plan.groups.size());
  std::size_t goals = 0;
  for (std::size_t g = 0; g < fine.size(); ++g) {
    const auto prob = read_problem(fine[g].problem, read_domain(fine[g].domain));
    EXPECT_EQ(prob.count("robot"), plan.groups[g].size());
    std::set<PlaceId> stems;
    for (auto r : plan.groups[g]) stems.insert(w.stem_of(w.robot_place(r)));
    for (const auto& a : plan.coarse)
      if (std::find(plan.groups[g].begin(), plan.groups[g].end(), a.robot) != plan.groups[g].end())
        for (auto p : {a.from, a.place})
          if (p.valid()) stems.insert(w.stem_of(p));
    EXPECT_EQ(prob.count("place"), w.submap({stems.begin(), stems.end()}).size()) << fine[g].name;
    goals += prob.goals.size();
  }
  EXPECT_EQ(goals, missions.size()) << "each delivery is the goal of exactly one group";
}

// ---------------------------------------------------------------- what POPF and VAL need (docs/pddl.md, issue 15)

/// The durative actions of a domain by name.
std::map<std::string, const Sx*> actions_of(const Sx& root) {
  std::map<std::string, const Sx*> out;
  for (const auto& it : root.items.at(0).items)
    if (it.list() && it.head() == ":durative-action") out[it.items.at(1).atom] = &it;
  return out;
}

/// The value after `key` (":condition", ":effect", ":parameters") in an action.
const Sx* after(const Sx& action, const std::string& key) {
  for (std::size_t k = 0; k + 1 < action.items.size(); ++k)
    if (!action.items[k].list() && action.items[k].atom == key) return &action.items[k + 1];
  return nullptr;
}

/// The timed parts of a condition or effect, `(at start X)` as "at start X".
std::set<std::string> timed_parts(const Sx& s) {
  std::set<std::string> out;
  auto one = [&](const Sx& x) {
    if (x.items.size() == 3) out.insert(x.head() + " " + x.items[1].atom + " " + Problem::render(x.items[2]));
  };
  if (s.head() == "and")
    for (std::size_t k = 1; k < s.items.size(); ++k) one(s.items[k]);
  else
    one(s);
  return out;
}

TEST_F(PddlTest, NoNameIsBothAPredicateAndAnAction) {
  std::vector<MissionSpec> missions = {delivery("d1", "water", "corridor2101"), delivery("d2", "coffee", "area12")};
  Plan plan;
  plan.groups = {{R("robot1"), R("robot2"), R("robot3")}};
  auto all = fine_pddl(w, missions, plan);
  all.push_back(coarse_pddl(w, missions));
  all.push_back(flat_pddl(w, missions));
  for (const auto& pp : all) {
    const auto d = read_domain(pp.domain);
    for (const auto& a : d.actions) EXPECT_FALSE(d.predicates.count(a)) << pp.name << ": " << a << " is both";
    for (const auto& f : d.functions) EXPECT_FALSE(d.predicates.count(f) || d.actions.count(f)) << pp.name << ": " << f;
    EXPECT_TRUE(d.actions.count("delivery_complete")) << "the paper's plan line stays an action";
    EXPECT_TRUE(d.predicates.count("delivered")) << "Listing 1's goal has its own name";
  }
  EXPECT_TRUE(
      read_problem(all.back().problem, read_domain(all.back().domain)).has_goal("(delivered water corridor2101)"));
}

TEST_F(PddlTest, EveryRobotActionTakesTheRobotsIdleResource) {
  std::vector<MissionSpec> missions = {delivery("d1", "water", "corridor2101")};
  for (const auto& pp : {flat_pddl(w, missions), coarse_pddl(w, missions)}) {
    const auto root = read_sx(pp.domain);
    std::size_t robot_actions = 0;
    for (const auto& [name, a] : actions_of(root)) {
      const Sx* params = after(*a, ":parameters");
      ASSERT_NE(params, nullptr) << name;
      const bool has_robot =
          std::any_of(params->items.begin(), params->items.end(), [](const Sx& x) { return x.atom == "?r"; });
      // the lifting helpers and the robot-less marker are bookkeeping, not something a robot does
      if (!has_robot || name == "located_in") continue;
      ++robot_actions;
      const auto cond = timed_parts(*after(*a, ":condition"));
      const auto eff = timed_parts(*after(*a, ":effect"));
      EXPECT_TRUE(cond.count("at start (idle ?r)")) << pp.name << " " << name;
      EXPECT_TRUE(eff.count("at start (not (idle ?r))")) << pp.name << " " << name;
      EXPECT_TRUE(eff.count("at end (idle ?r)")) << pp.name << " " << name;
    }
    EXPECT_GE(robot_actions, 6u) << pp.name;
    const auto prob = read_problem(pp.problem, read_domain(pp.domain));
    for (const auto* r : {"robot1", "robot2", "robot3"})
      EXPECT_TRUE(prob.has_init(std::string("(idle ") + r + ")")) << pp.name << " " << r;
  }
}

TEST_F(PddlTest, AProblemWithoutAGoalIsNotWrittenAndSaysWhy) {
  for (const auto& pp : {flat_pddl(w, {}), coarse_pddl(w, {})}) {
    EXPECT_TRUE(pp.problem.empty()) << pp.name;
    EXPECT_NE(pp.note.find("no goal"), std::string::npos) << pp.name << ": " << pp.note;
    EXPECT_FALSE(pp.domain.empty());
  }
  // robot2's group has no mission: no problem, and the note names its robots
  Plan plan;
  plan.groups = {{R("robot3")}, {R("robot2")}};
  plan.assignment = {2};
  Action into21 = make(ActionType::move, "robot3", "area20", "area21", nullptr, 10'001, 3'340);
  plan.coarse = {into21};
  const auto fine = fine_pddl(w, {delivery("d1", "water", "corridor2101")}, plan);
  ASSERT_EQ(fine.size(), 2u);
  EXPECT_FALSE(fine[0].problem.empty());
  EXPECT_TRUE(fine[0].note.empty());
  EXPECT_TRUE(fine[1].problem.empty());
  EXPECT_NE(fine[1].note.find("robot2"), std::string::npos) << fine[1].note;
}

TEST_F(PddlTest, ReadsPopfOutputWithItsProgressLines) {
  // POPF's stdout as it prints it: progress lines that are not comments, then the plan
  const std::string popf =
      "Number of literals: 52\n"
      "Constructing lookup tables: [10%] [20%] [30%] [40%] [50%] [60%] [70%] [80%] [90%] [100%]\n"
      "Post filtering unreachable actions:  [10%] [20%] [30%] [40%] [50%] [60%] [70%] [80%] [90%] [100%]\n"
      "\x1b[01;34mNo analytic limits found, not considering limit effects of goal-only operators\x1b[00m\n"
      "64% of the ground temporal actions in this problem are compression-safe\n"
      "Initial heuristic = 4.000, admissible cost estimate 0.000\n"
      "b (3.000 | 10.000)b (2.000 | 13.341)b (1.000 | 23.342)\n"
      ";;;; Solution Found\n"
      "; States evaluated: 12\n"
      "; Cost: 23.343\n"
      "; Time 0.01\n"
      "0.000: (pick_up robot3 corridor2001 water)  [10.000]\n"
      "10.001: (goto_place robot3 corridor2001 corridor2101)  [3.340]\n"
      "13.342: (drop_off robot3 corridor2101 water)  [10.000]\n"
      "23.343: (delivery_complete corridor2101 water)  [0.001]\n";
  const auto a = plan_from_text(w, {delivery("d1", "water", "corridor2101")}, popf);
  ASSERT_EQ(a.size(), 4u);
  EXPECT_EQ(a[0].type, ActionType::pick_up);
  EXPECT_EQ(a[3].type, ActionType::complete);
  EXPECT_EQ(a[3].robot, R("robot3"));
  EXPECT_EQ(a[3].mission, 0);
  // output with no plan line at all (POPF's "Problem unsolvable!") is an error, not an empty plan
  try {
    (void)plan_from_text(w, {}, "Number of literals: 52\n;; Problem unsolvable!\nProblem unsolvable!\n");
    ADD_FAILURE() << "no error for text without a plan line";
  } catch (const PlanParseError& e) {
    EXPECT_EQ(e.line(), 1u);
    EXPECT_NE(std::string(e.what()).find("no plan line"), std::string::npos) << e.what();
  }
}

// POPF starts the robot-less delivery_complete 1 ms after the drop-off while the robot drives on; the
// marker is not that robot's busy time, so fleetd's validator agrees with VAL.
TEST(PddlPaper, ADeliveryMarkerDuringTheRobotsNextMoveIsValid) {
  const PaperCase c{1, 4, {2504, 401}, {2804, 103, 3302}, {3001, 601, 803}};  // two robots, three deliveries
  World w(paper_case_world(c));
  const auto missions = paper_case_missions(c);
  PlanRequest request;
  request.world = &w;
  request.missions = missions;
  InlineExecutor inline_executor;
  Plan plan = make_planner("hierarchical")->solve(request, inline_executor);
  ASSERT_EQ(plan.status, PlanStatus::complete);
  std::size_t moved = 0;
  for (auto& m : plan.actions) {
    if (m.type != ActionType::complete || !m.object.valid()) continue;
    const Action* next = nullptr;  // the robot's next move after the marker
    for (const auto& a : plan.actions)
      if (a.robot == m.robot && a.type == ActionType::goto_place && a.start >= m.start &&
          (!next || a.start < next->start))
        next = &a;
    if (!next) continue;
    m.start = next->start + 1;
    ++moved;
  }
  ASSERT_GT(moved, 0u) << "some robot drives on after a delivery";
  Plan back = plan;
  back.actions = plan_from_text(w, missions, plan_to_text(w, plan.actions));
  const auto verdict = validate(w, missions, back);
  EXPECT_TRUE(verdict.ok()) << verdict.violation->rule << ": " << verdict.violation->message;
}

// The 24 cases of the paper's Table 4, planned hierarchically: in every group's problem, each leaf the
// group's part of fleetd's plan moves into is free at that time (robots of other groups leave it at the
// plan's times, as timed initial literals), and no problem has an empty goal.
TEST(PddlPaper, EveryLeafAGroupPlanEntersIsFreeInItsProblemThen) {
  const std::vector<PaperCase> cases = {
      {1, 1, {3405, 2004}, {2802, 2004, 3005}, {403, 3502, 1201}},
      {1, 2, {804, 1902}, {1104, 2805, 3303}, {2002, 3504, 1105}},
      {1, 3, {1003, 805}, {1204, 305, 2401}, {603, 1901, 1702}},
      {1, 4, {2504, 401}, {2804, 103, 3302}, {3001, 601, 803}},
      {1, 5, {2802, 2303}, {3104, 2301, 1803}, {2403, 1802, 3302}},
      {1, 6, {3203, 3604}, {105, 805, 3101}, {1801, 2601, 1302}},
      {1, 7, {3005, 3602}, {2902, 2304, 102}, {1002, 3102, 1104}},
      {1, 8, {2404, 1405}, {3201, 602, 802}, {303, 3505, 103}},
      {2, 1, {3003, 203, 802}, {2001, 3302, 604}, {2101, 2403, 1202}},
      {2, 2, {3501, 303, 2103}, {2701, 3601, 104}, {3105, 703, 605}},
      {2, 3, {904, 605, 1703}, {1804, 503, 2902}, {904, 802, 2602}},
      {2, 4, {1905, 803, 1702}, {1202, 2205, 2101}, {1002, 3002, 1102}},
      {2, 5, {2205, 3603, 604}, {2301, 1005, 2201}, {2602, 602, 705}},
      {2, 6, {2305, 1804, 3401}, {1502, 1103, 2203}, {1705, 101, 1904}},
      {2, 7, {1904, 2304, 3203}, {3403, 405, 3102}, {2105, 901, 1104}},
      {2, 8, {502, 805, 3105}, {2401, 2101, 603}, {2901, 1002, 1704}},
      {3, 1, {3205, 1504, 1005, 2404}, {1201, 1505, 2801}, {801, 2902, 2402}},
      {3, 2, {3203, 2004, 305, 202}, {3303, 301, 2601}, {502, 2103, 204}},
      {3, 3, {2201, 1501, 1305, 2101}, {3601, 802, 903}, {2802, 1602, 2403}},
      {3, 4, {2702, 202, 102, 302}, {3404, 1604, 703}, {2201, 3204, 3601}},
      {3, 5, {504, 2903, 2005, 3105}, {2204, 1104, 1405}, {3105, 604, 2205}},
      {3, 6, {3201, 1105, 605, 1303}, {1102, 1205, 2304}, {2502, 904, 1403}},
      {3, 7, {2902, 804, 701, 3403}, {1105, 2402, 1004}, {1604, 804, 2101}},
      {3, 8, {1702, 2703, 305, 701}, {3501, 2305, 3002}, {405, 1202, 2704}},
  };
  std::size_t timed = 0, entered_after_a_robot_left = 0, skipped = 0;
  for (const auto& c : cases) {
    const std::string tag = "case " + std::to_string(c.case_no) + "-" + std::to_string(c.instance);
    World w(paper_case_world(c));
    const auto missions = paper_case_missions(c);
    PlanRequest request;
    request.world = &w;
    request.missions = missions;
    InlineExecutor inline_executor;
    const Plan plan = make_planner("hierarchical")->solve(request, inline_executor);
    ASSERT_EQ(plan.status, PlanStatus::complete) << tag;
    const auto fine = fine_pddl(w, missions, plan);
    ASSERT_EQ(fine.size(), plan.groups.size()) << tag;
    for (std::size_t g = 0; g < fine.size(); ++g) {
      const auto& group = plan.groups[g];
      if (fine[g].problem.empty()) {
        ++skipped;
        for (const auto& a : plan.actions)  // only a group without missions has no problem
          EXPECT_FALSE(a.mission >= 0 && std::find(group.begin(), group.end(), a.robot) != group.end())
              << tag << " " << fine[g].name << ": " << fine[g].note;
        continue;
      }
      EXPECT_EQ(fine[g].problem.find("(:goal (and\n  ))"), std::string::npos) << tag << " " << fine[g].name;
      const auto prob = read_problem(fine[g].problem, read_domain(fine[g].domain));
      EXPECT_FALSE(prob.goals.empty()) << tag << " " << fine[g].name;
      timed += prob.timed.size();
      if (!prob.timed.empty()) {
        EXPECT_NE(fine[g].domain.find(":timed-initial-literals"), std::string::npos) << tag << " " << fine[g].name;
      }
      // replay: timed literals and the group's own moves (free taken at a move's start, given at its end)
      struct Event {
        Millis t;
        int order;  // 0 gives a place back, 1 checks and takes one
        std::string place;
        bool free;
      };
      std::vector<Event> ev;
      std::set<std::string> free;
      for (const auto& f : prob.init)
        if (f.head() == "free") free.insert(f.items.at(1).atom);
      for (const auto& [t, lit] : prob.timed) {
        const bool neg = lit.head() == "not";
        const Sx& fact = neg ? lit.items.at(1) : lit;
        ASSERT_EQ(fact.head(), "free");
        ev.push_back({t, neg ? 1 : 0, fact.items.at(1).atom, !neg});
        if (!neg) {  // a place given back that a robot of this group had entered before would be a clash
          for (const auto& a : plan.actions)
            if (a.type == ActionType::goto_place && std::find(group.begin(), group.end(), a.robot) != group.end() &&
                w.place(a.from).name == fact.items.at(1).atom && a.start >= t)
              ++entered_after_a_robot_left;
        }
      }
      for (const auto& a : plan.actions) {
        if (a.type != ActionType::goto_place || std::find(group.begin(), group.end(), a.robot) == group.end()) continue;
        ev.push_back({a.start, 2, w.place(a.place).name, false});
        ev.push_back({a.end(), 0, w.place(a.from).name, true});
      }
      std::stable_sort(ev.begin(), ev.end(),
                       [](const Event& x, const Event& y) { return std::tie(x.t, x.order) < std::tie(y.t, y.order); });
      for (const auto& e : ev) {
        if (e.order == 2) {
          EXPECT_TRUE(free.count(e.place)) << tag << " " << fine[g].name << ": the group enters " << e.place << " at "
                                           << e.t << " ms, which the problem does not free by then";
          free.erase(e.place);
        } else if (e.free) {
          free.insert(e.place);
        } else {
          free.erase(e.place);
        }
      }
    }
  }
  EXPECT_GT(timed, 0u) << "some group shares its sub-map with a robot of another group";
  EXPECT_GT(entered_after_a_robot_left, 0u) << "some group enters a leaf another group's robot leaves (case 1-4 g1)";
  EXPECT_GT(skipped, 0u) << "some group of the 24 cases has no mission";
}

// fleetd's coarse plan timed in the coarse problem's own numbers: each robot's actions one after another,
// move durations from the problem's stem distances, move or move_same by the stem's occupants at the start,
// and a robot-less delivery_complete after each delivering give.
TEST(PddlPaper, TheCoarsePlanIsTimedLikeTheCoarseProblem) {
  const PaperCase c{1, 4, {2504, 401}, {2804, 103, 3302}, {3001, 601, 803}};
  World w(paper_case_world(c));
  const auto missions = paper_case_missions(c);
  PlanRequest request;
  request.world = &w;
  request.missions = missions;
  InlineExecutor inline_executor;
  const Plan plan = make_planner("hierarchical")->solve(request, inline_executor);
  ASSERT_EQ(plan.status, PlanStatus::complete);
  const auto cp = coarse_pddl_plan(w, missions, plan);
  const auto coarse = coarse_pddl(w, missions);
  const auto prob = read_problem(coarse.problem, read_domain(coarse.domain));
  std::map<std::string, double> dist;
  for (const auto& f : prob.init)
    if (f.head() == "=" && f.items.at(1).head() == "distance")
      dist[f.items[1].items.at(1).atom + " " + f.items[1].items.at(2).atom] = std::stod(f.items.at(2).atom);
  std::vector<Millis> free_at(w.robot_count(), 0);
  std::map<std::string, int> occupants;
  for (std::uint32_t r = 0; r < w.robot_count(); ++r) ++occupants[w.place(w.stem_of(w.robot_place(RobotId{r}))).name];
  std::vector<std::pair<Millis, std::string>> leaves;  // (end of a move, stem it leaves)
  std::set<std::string> delivered;
  std::vector<Action> sorted = cp;
  std::stable_sort(sorted.begin(), sorted.end(), [](const Action& x, const Action& y) { return x.start < y.start; });
  for (const auto& a : sorted) {
    if (a.type == ActionType::complete) {
      EXPECT_FALSE(a.robot.valid()) << "the marker names no robot";
      delivered.insert(w.object(a.object).name + " " + w.place(a.place).name);
      continue;
    }
    ASSERT_TRUE(a.robot.valid());
    EXPECT_GE(a.start, free_at[a.robot.v]) << "one action at a time per robot";
    free_at[a.robot.v] = a.end() + 1;
    if (a.type != ActionType::move && a.type != ActionType::move_same) continue;
    const std::string from = w.place(a.from).name, to = w.place(a.place).name;
    ASSERT_TRUE(dist.count(from + " " + to)) << from << " " << to;
    EXPECT_EQ(a.duration, std::llround(dist[from + " " + to] / w.robot(a.robot).speed * 1000));
    std::erase_if(leaves, [&](const auto& l) {
      if (l.first >= a.start) return false;
      --occupants[l.second];
      return true;
    });
    EXPECT_EQ(a.type == ActionType::move, occupants[to] == 0) << "at " << a.start << " into " << to;
    ++occupants[to];
    leaves.emplace_back(a.end(), from);
  }
  for (const auto& g : prob.goals)
    EXPECT_TRUE(delivered.count(g.items.at(1).atom + " " + g.items.at(2).atom)) << Problem::render(g);
  EXPECT_EQ(delivered.size(), missions.size());
}

}  // namespace
}  // namespace fleetd::core
