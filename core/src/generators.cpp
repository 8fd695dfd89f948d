#include <fleetd/core/generators.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <stdexcept>

namespace fleetd::core {

namespace {

/// Positions are rounded to the micrometre so that files show 20.04, not 20.040000000000003.
double tidy(double v) { return std::round(v * 1e6) / 1e6; }

Position at(double x, double y) { return {tidy(x), tidy(y)}; }

// ---- portable randomness: mt19937_64 is specified bit for bit; the library's distributions are not.
std::uint64_t below(std::mt19937_64& g, std::uint64_t n) {
  const std::uint64_t max = std::numeric_limits<std::uint64_t>::max();
  const std::uint64_t limit = max - max % n;  // [0, limit) holds a whole number of copies of [0, n)
  std::uint64_t x = g();
  while (x >= limit) x = g();
  return x % n;
}

double unit(std::mt19937_64& g) { return static_cast<double>(g() >> 11) * 0x1.0p-53; }

template <class T>
void shuffle(std::vector<T>& v, std::mt19937_64& g) {
  for (std::size_t i = v.size(); i > 1; --i) std::swap(v[i - 1], v[below(g, i)]);
}

RobotSpec paper_robot(std::string name, std::string place) {
  RobotSpec r;
  r.name = std::move(name);
  r.speed = 1.0;
  r.can_use = {"box", "charger"};
  r.times.pick_up = 10'000;
  r.times.drop_off = 10'000;
  r.place = std::move(place);
  return r;
}

ObjectSpec box(std::string name, std::string place) {
  ObjectSpec o;
  o.name = std::move(name);
  o.cls = "box";
  o.place = std::move(place);
  return o;
}

std::vector<ObjectSpec> paper_chargers() {
  ObjectSpec c1{"charger1", "charger", "area3", "", {paper_leaf(3, 5), paper_leaf(3, 4)}};
  ObjectSpec c2{"charger2", "charger", "area6", "", {paper_leaf(6, 5)}};
  return {c1, c2};
}

/// The paper's places and connections, without robots or objects.
WorldSpec paper_map() {
  WorldSpec w;
  const int n = kPaperSide * kPaperSide;
  auto centre = [](int area) {
    const int row = (area - 1) / kPaperSide, col = (area - 1) % kPaperSide;
    return Position{col * kPaperSpacing, row * kPaperSpacing};
  };
  for (int a = 1; a <= n; ++a) {
    const auto c = centre(a);
    w.places.push_back({"area" + std::to_string(a), "area", at(c.x, c.y), "", "", false});
  }
  // leaf 01 east, 02 north, 03 centre, 04 south, 05 west (y grows south, so north is -y)
  const std::array<std::array<double, 2>, 5> offset{
      {{kPaperArm, 0}, {0, -kPaperArm}, {0, 0}, {0, kPaperArm}, {-kPaperArm, 0}}};
  for (int a = 1; a <= n; ++a) {
    const auto c = centre(a);
    for (int l = 1; l <= 5; ++l) {
      const auto& d = offset[static_cast<std::size_t>(l - 1)];
      w.places.push_back(
          {paper_leaf(a, l), "corridor", at(c.x + d[0], c.y + d[1]), "area" + std::to_string(a), "", false});
    }
  }
  for (int a = 1; a <= n; ++a) {
    for (int l : {1, 2, 4, 5}) w.connections.push_back({paper_leaf(a, l), paper_leaf(a, 3), kPaperArm, false});
  }
  for (int a = 1; a <= n; ++a) {
    const int col = (a - 1) % kPaperSide, row = (a - 1) / kPaperSide;
    if (col + 1 < kPaperSide) w.connections.push_back({paper_leaf(a, 1), paper_leaf(a + 1, 5), kPaperArm, false});
    if (row + 1 < kPaperSide)
      w.connections.push_back({paper_leaf(a, 4), paper_leaf(a + kPaperSide, 2), kPaperArm, false});
  }
  return w;
}

// ---- grid worlds
enum Side : int { east = 0, south = 1, west = 2, north = 3 };
constexpr std::array<int, 4> kArmLeaf{1, 4, 5, 2};  // leaf numbers of the E, S, W, N arms (the paper's)
constexpr int kHubLeaf = 3;

struct DisjointSets {
  std::vector<std::uint32_t> parent;
  explicit DisjointSets(std::size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0u); }
  std::uint32_t find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  bool unite(std::uint32_t a, std::uint32_t b) {
    a = find(a), b = find(b);
    if (a == b) return false;
    parent[a] = b;
    return true;
  }
};

void check(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument("grid_world: " + what);
}

}  // namespace

std::string paper_leaf(int area, int leaf) {
  std::string l = std::to_string(leaf);
  if (l.size() < 2) l.insert(0, "0");
  return "corridor" + std::to_string(area) + l;
}

WorldSpec paper_world() {
  WorldSpec w = paper_map();
  w.name = "paper-6x6";
  w.robots = {paper_robot("robot1", paper_leaf(30, 3)), paper_robot("robot2", paper_leaf(2, 3)),
              paper_robot("robot3", paper_leaf(8, 2))};
  w.objects = paper_chargers();
  w.objects.push_back(box("water", paper_leaf(20, 1)));
  w.objects.push_back(box("drink", paper_leaf(33, 2)));
  w.objects.push_back(box("coffee", paper_leaf(6, 4)));
  return w;
}

WorldSpec intersection_world() {
  WorldSpec w = paper_map();
  w.name = "intersection";
  w.robots = {paper_robot("robot1", paper_leaf(5, 4)), paper_robot("robot2", paper_leaf(5, 5))};
  w.objects = paper_chargers();
  return w;
}

WorldSpec charging_world() {
  WorldSpec w = paper_map();
  w.name = "charging";
  w.robots = {paper_robot("robot1", paper_leaf(2, 3)), paper_robot("robot2", paper_leaf(9, 4))};
  w.objects = paper_chargers();
  return w;
}

WorldSpec grid_world(const GridParams& p) {
  check(p.stems_x >= 1 && p.stems_y >= 1, "stems_x and stems_y must be at least 1");
  check(static_cast<long long>(p.stems_x) * p.stems_y <= 1'000'000, "at most 1,000,000 stems");
  check(p.leaves_per_stem >= 1 && p.leaves_per_stem <= 99, "leaves_per_stem must be in 1..99");
  check(p.robots >= 0 && p.objects >= 0 && p.chargers >= 0, "counts must not be negative");
  check(p.dead_end_ratio >= 0 && p.dead_end_ratio <= 1, "dead_end_ratio must be in [0, 1]");
  check(p.narrow_ratio >= 0 && p.narrow_ratio <= 1, "narrow_ratio must be in [0, 1]");
  check(std::isfinite(p.distance) && p.distance > 0, "distance must be positive");
  check(std::isfinite(p.speed_min) && std::isfinite(p.speed_max) && p.speed_min > 0 && p.speed_max >= p.speed_min,
        "speeds must satisfy 0 < speed_min <= speed_max");
  check(p.restricted_robots >= 0 && p.restricted_robots <= p.robots, "restricted_robots must be in 0..robots");

  const int nx = p.stems_x, ny = p.stems_y, L = p.leaves_per_stem;
  const std::size_t n_stems = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  const std::size_t n_leaves = n_stems * static_cast<std::size_t>(L);
  check(static_cast<std::size_t>(p.robots) <= n_leaves, "more robots than leaves");
  check(static_cast<std::size_t>(p.objects) <= n_leaves, "more objects than leaves");
  check(static_cast<std::size_t>(p.chargers) <= n_leaves, "more chargers than leaves");

  std::mt19937_64 rng(p.seed);
  WorldSpec w;
  w.name = !p.name.empty() ? p.name
                           : "grid-" + std::to_string(nx) + "x" + std::to_string(ny) + "-l" + std::to_string(L) + "-s" +
                                 std::to_string(p.seed);
  const double d = p.distance, spacing = 3 * d;
  const int arms = std::min(L - 1, 4);

  std::vector<char> narrow(n_stems, 0);
  if (p.narrow_ratio > 0)
    for (auto& f : narrow) f = unit(rng) < p.narrow_ratio ? 1 : 0;

  // ---- places: every stem first (area1 top left, row by row), then each stem's leaves by leaf number
  w.places.reserve(n_stems + n_leaves);
  auto stem_name = [](std::size_t s) { return "area" + std::to_string(s + 1); };
  for (std::size_t s = 0; s < n_stems; ++s) {
    const double cx = static_cast<double>(s % static_cast<std::size_t>(nx)) * spacing;
    const double cy = static_cast<double>(s / static_cast<std::size_t>(nx)) * spacing;
    w.places.push_back({stem_name(s), "area", at(cx, cy), "", "", false});
  }
  // port[s][side]: the leaf (leaf number) of stem s that links toward that side
  std::vector<std::array<int, 4>> port(n_stems);
  for (std::size_t s = 0; s < n_stems; ++s) {
    const int area = static_cast<int>(s) + 1;
    const auto c = w.places[s].position;
    const std::string stem = stem_name(s);
    auto add_leaf = [&](int leaf, const std::string& type, double x, double y) {
      w.places.push_back({paper_leaf(area, leaf), type, at(x, y), stem, "", false});
    };
    if (narrow[s]) {
      // a line west to east, leaves 01..L; the middle leaf meets the north and south neighbours
      const double step = L > 1 ? 2 * d / (L - 1) : 0;
      for (int j = 0; j < L; ++j) add_leaf(j + 1, "narrow", c.x - (L > 1 ? d : 0) + j * step, c.y);
      for (int j = 1; j < L; ++j) w.connections.push_back({paper_leaf(area, j), paper_leaf(area, j + 1), d, false});
      port[s] = {L, L / 2 + 1, 1, L / 2 + 1};
      continue;
    }
    // hub, arms E, S, W, N (as many as there are leaves), then dead-end arms out along the diagonals
    std::vector<std::pair<int, Position>> leaves;
    leaves.push_back({kHubLeaf, c});
    const std::array<std::array<double, 2>, 4> dir{{{1, 0}, {0, 1}, {-1, 0}, {0, -1}}};
    port[s] = {kHubLeaf, kHubLeaf, kHubLeaf, kHubLeaf};
    for (int a = 0; a < arms; ++a) {
      const auto ua = static_cast<std::size_t>(a);
      leaves.push_back({kArmLeaf[ua], Position{c.x + dir[ua][0] * d, c.y + dir[ua][1] * d}});
      port[s][ua] = kArmLeaf[ua];
      w.connections.push_back({paper_leaf(area, kArmLeaf[ua]), paper_leaf(area, kHubLeaf), d, false});
    }
    const std::array<std::array<double, 2>, 4> diag{{{1, -1}, {1, 1}, {-1, 1}, {-1, -1}}};
    for (int leaf = 6; leaf <= L; ++leaf) {
      const int k = leaf - 6, depth = k / 4 + 1;
      const auto& dg = diag[static_cast<std::size_t>(k % 4)];
      const double off = depth * d / std::sqrt(2.0);
      leaves.push_back({leaf, Position{c.x + dg[0] * off, c.y + dg[1] * off}});
      const int prev = depth == 1 ? kHubLeaf : leaf - 4;
      w.connections.push_back({paper_leaf(area, leaf), paper_leaf(area, prev), d, false});
    }
    std::sort(leaves.begin(), leaves.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    for (const auto& [leaf, pos] : leaves) add_leaf(leaf, "corridor", pos.x, pos.y);
  }

  // ---- links between neighbouring stems: a random spanning tree always, the rest unless made dead ends
  struct Link {
    std::uint32_t a, b;
    bool horizontal;
  };
  std::vector<Link> links;
  for (std::size_t s = 0; s < n_stems; ++s) {
    const auto x = s % static_cast<std::size_t>(nx), y = s / static_cast<std::size_t>(nx);
    if (x + 1 < static_cast<std::size_t>(nx))
      links.push_back({static_cast<std::uint32_t>(s), static_cast<std::uint32_t>(s + 1), true});
    if (y + 1 < static_cast<std::size_t>(ny))
      links.push_back(
          {static_cast<std::uint32_t>(s), static_cast<std::uint32_t>(s + static_cast<std::size_t>(nx)), false});
  }
  std::vector<char> keep(links.size(), 1);
  if (p.dead_end_ratio > 0) {
    std::vector<std::uint32_t> order(links.size());
    std::iota(order.begin(), order.end(), 0u);
    shuffle(order, rng);
    DisjointSets sets(n_stems);
    for (auto i : order)
      if (!sets.unite(links[i].a, links[i].b)) keep[i] = unit(rng) < p.dead_end_ratio ? 0 : 1;
  }
  for (std::size_t i = 0; i < links.size(); ++i) {
    if (!keep[i]) continue;
    const auto& l = links[i];
    const int from = port[l.a][l.horizontal ? east : south], to = port[l.b][l.horizontal ? west : north];
    w.connections.push_back(
        {paper_leaf(static_cast<int>(l.a) + 1, from), paper_leaf(static_cast<int>(l.b) + 1, to), d, false});
  }

  // ---- robots on distinct random leaves; restricted robots only on "corridor" leaves
  std::vector<std::uint32_t> leaf_ids(n_leaves);
  std::iota(leaf_ids.begin(), leaf_ids.end(), static_cast<std::uint32_t>(n_stems));
  auto shuffled = [&] {
    auto v = leaf_ids;
    shuffle(v, rng);
    return v;
  };
  {
    auto order = shuffled();
    std::vector<char> taken(w.places.size(), 0);
    std::size_t next = 0;
    for (int r = 0; r < p.robots; ++r) {
      const bool restricted = r < p.restricted_robots;
      std::size_t i = next;
      while (i < order.size() && (taken[order[i]] || (restricted && w.places[order[i]].type != "corridor"))) ++i;
      check(i < order.size(), "not enough corridor leaves for the restricted robots");
      taken[order[i]] = 1;
      while (next < order.size() && taken[order[next]]) ++next;
      RobotSpec rs = paper_robot("robot" + std::to_string(r + 1), w.places[order[i]].name);
      if (p.speed_max > p.speed_min)
        rs.speed = std::max(0.01, std::round((p.speed_min + unit(rng) * (p.speed_max - p.speed_min)) * 100) / 100);
      else
        rs.speed = p.speed_min;
      if (restricted) rs.can_go_through = {"corridor"};
      w.robots.push_back(std::move(rs));
    }
  }
  // ---- boxes and chargers, each on distinct leaves
  {
    auto order = shuffled();
    for (int o = 0; o < p.objects; ++o)
      w.objects.push_back(box("box" + std::to_string(o + 1), w.places[order[static_cast<std::size_t>(o)]].name));
  }
  {
    auto order = shuffled();
    for (int c = 0; c < p.chargers; ++c) {
      const auto& leaf = w.places[order[static_cast<std::size_t>(c)]];
      w.objects.push_back({"charger" + std::to_string(c + 1), "charger", leaf.inside, "", {leaf.name}});
    }
  }
  return w;
}

GridParams random_grid_params(std::uint64_t seed, int min_side, int max_side, int max_robots, int max_boxes) {
  std::mt19937_64 rng(seed);
  auto pick = [&](int lo, int hi) { return lo + static_cast<int>(rng() % static_cast<std::uint64_t>(hi - lo + 1)); };
  GridParams gp;
  gp.stems_x = pick(min_side, max_side);
  gp.stems_y = pick(min_side, max_side);
  gp.leaves_per_stem = pick(3, 5);
  const int third = std::max(1, gp.stems_x * gp.stems_y * gp.leaves_per_stem / 3);
  gp.robots = pick(1, std::max(1, std::min(max_robots, third)));
  gp.objects = pick(1, std::max(1, std::min(max_boxes, third)));
  gp.chargers = 0;
  gp.seed = rng();
  gp.dead_end_ratio = static_cast<double>(pick(0, 3)) * 0.1;
  gp.narrow_ratio = static_cast<double>(pick(0, 2)) * 0.1;
  gp.speed_min = 0.5;
  gp.speed_max = 1.5;
  return gp;
}

std::vector<MissionSpec> grid_deliveries(const World& w, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<MissionSpec> out;
  for (const auto& o : w.spec().objects) {
    if (o.cls != "box") continue;
    MissionSpec m;
    m.id = "d-" + o.name;
    m.type = MissionType::delivery;
    m.object = o.name;
    m.target = w.place(w.leaves()[rng() % w.leaves().size()]).name;
    out.push_back(std::move(m));
  }
  return out;
}

}  // namespace fleetd::core
