#include <fleetd/core/generators.hpp>
#include <fleetd/core/paper_cases.hpp>

#include <stdexcept>

namespace fleetd::core {

std::string paper_corridor(int id) {
  int area = id / 100, leaf = id % 100;
  if (area < 1 || area > kPaperSide * kPaperSide || leaf < 1 || leaf > 5)
    throw std::invalid_argument("corridor ID " + std::to_string(id) + " is not in the 6 x 6 world");
  return paper_leaf(area, leaf);
}

namespace {
std::string object_name(const PaperCase& c, std::size_t i) {
  // Case 2 instance 1 is the one the paper draws, with named objects (Figures 17-18, Listing 8)
  static const char* named[] = {"water", "drink", "coffee"};
  if (c.case_no == 2 && c.instance == 1 && i < 3) return named[i];
  return "object" + std::to_string(i + 1);
}
}  // namespace

WorldSpec paper_case_world(const PaperCase& c) {
  WorldSpec w = paper_world();
  auto robot_template = w.robots.front();
  w.robots.clear();
  std::vector<ObjectSpec> kept;
  for (auto& o : w.objects)
    if (o.cls != "box") kept.push_back(o);
  w.objects = kept;
  for (std::size_t i = 0; i < c.robots.size(); ++i) {
    auto r = robot_template;
    r.name = "robot" + std::to_string(i + 1);
    r.place = paper_corridor(c.robots[i]);
    w.robots.push_back(r);
  }
  for (std::size_t i = 0; i < c.objects.size(); ++i) {
    ObjectSpec o;
    o.name = object_name(c, i);
    o.cls = "box";
    o.place = paper_corridor(c.objects[i]);
    w.objects.push_back(o);
  }
  w.name = "paper-case" + std::to_string(c.case_no) + "-" + std::to_string(c.instance);
  return w;
}

std::vector<MissionSpec> paper_case_missions(const PaperCase& c) {
  std::vector<MissionSpec> ms;
  for (std::size_t i = 0; i < c.objects.size() && i < c.targets.size(); ++i) {
    MissionSpec m;
    m.type = MissionType::delivery;
    m.object = object_name(c, i);
    m.id = "deliver-" + m.object;
    m.target = paper_corridor(c.targets[i]);
    ms.push_back(m);
  }
  return ms;
}

}  // namespace fleetd::core
