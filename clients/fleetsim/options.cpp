#include "options.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>

namespace fleetsim {

using nlohmann::json;

namespace {

double parse_number(const std::string& text, const std::string& what) {
  double v = 0;
  auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (text.empty() || ec != std::errc{} || end != text.data() + text.size() || !std::isfinite(v) || v < 0)
    throw OptionError(what + ": '" + text + "' is not a non-negative number");
  return v;
}

const char* kind_name(Failure::Kind k) { return k == Failure::Kind::block ? "block" : "break"; }

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

}  // namespace

Failure parse_failure_flag(Failure::Kind kind, const std::string& text) {
  Failure f;
  f.kind = kind;
  f.source = std::string("--") + kind_name(kind) + " " + text;
  auto at = text.rfind('@');
  if (at == std::string::npos || at == 0 || at + 1 == text.size())
    throw OptionError(f.source + ": expected NAME@PERCENT% or NAME@SECONDS (e.g. robot1@30% or a-b@12.0)");
  auto name = text.substr(0, at);
  auto when = text.substr(at + 1);
  if (when.back() == '%') {
    f.percent = true;
    when.pop_back();
  }
  f.at = parse_number(when, f.source);
  if (f.percent && f.at > 100) throw OptionError(f.source + ": a percentage is 0..100");
  // provisional: a robot or a place; "A-B" may be a connection (resolve_failures decides)
  f.robot = name;
  f.place = name;
  return f;
}

std::pair<std::string, double> parse_delay_flag(const std::string& text) {
  auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw OptionError("--delay " + text + ": expected ROBOT=SECONDS (e.g. robot1=2.5)");
  return {text.substr(0, eq), parse_number(text.substr(eq + 1), "--delay " + text)};
}

namespace {

[[noreturn]] void bad(const std::string& path, const std::string& field, const std::string& msg) {
  throw OptionError("scenario " + path + ": " + (field.empty() ? std::string("(document)") : field) + ": " + msg);
}

void only_keys(const std::string& path, const std::string& where, const json& j,
               std::initializer_list<const char*> keys) {
  for (const auto& item : j.items()) {
    const std::string& k = item.key();
    if (!k.empty() && k[0] == '$') continue;
    if (std::none_of(keys.begin(), keys.end(), [&](const char* x) { return k == x; }))
      bad(path, where.empty() ? k : where + "." + k, "unknown field");
  }
}

double number(const std::string& path, const std::string& field, const json& v, double lo, double hi) {
  if (!v.is_number()) bad(path, field, "must be a number");
  double d = v.get<double>();
  if (!std::isfinite(d) || d < lo || d > hi)
    bad(path, field, "must be in " + std::to_string(lo) + ".." + std::to_string(hi));
  return d;
}

std::string string(const std::string& path, const std::string& field, const json& v) {
  if (!v.is_string() || v.get_ref<const std::string&>().empty()) bad(path, field, "must be a non-empty string");
  return v.get<std::string>();
}

}  // namespace

void load_scenario(const std::string& path, Options& out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw OptionError("scenario " + path + ": cannot read the file");
  std::ostringstream ss;
  ss << in.rdbuf();
  json j;
  try {
    j = json::parse(ss.str());
  } catch (const json::parse_error& e) {
    bad(path, "", std::string("not valid JSON (at byte ") + std::to_string(e.byte) + ")");
  }
  if (!j.is_object()) bad(path, "", "a scenario is a JSON object");
  only_keys(path, "", j, {"speedup", "noise", "seed", "robots", "delays", "failures", "timeout_s", "until_complete"});
  if (j.contains("speedup")) out.speedup = number(path, "speedup", j["speedup"], 0.001, 1e6);
  if (j.contains("noise")) out.noise = number(path, "noise", j["noise"], 0, 0.9);
  if (j.contains("seed")) {
    if (!j["seed"].is_number_unsigned()) bad(path, "seed", "must be a non-negative integer");
    out.seed = j["seed"].get<std::uint64_t>();
  }
  if (j.contains("timeout_s")) out.timeout_s = number(path, "timeout_s", j["timeout_s"], 0, 1e7);
  if (j.contains("until_complete")) {
    if (!j["until_complete"].is_boolean()) bad(path, "until_complete", "must be true or false");
    out.until_complete = j["until_complete"].get<bool>();
  }
  if (j.contains("robots")) {
    const auto& r = j["robots"];
    if (!r.is_array()) bad(path, "robots", "must be an array of robot names");
    out.robots.clear();
    for (std::size_t i = 0; i < r.size(); ++i)
      out.robots.push_back(string(path, "robots[" + std::to_string(i) + "]", r[i]));
  }
  if (j.contains("delays")) {
    const auto& d = j["delays"];
    if (!d.is_object()) bad(path, "delays", "must be an object {robot: seconds}");
    for (const auto& [k, v] : d.items()) out.delays[k] = number(path, "delays." + k, v, 0, 1e7);
  }
  if (j.contains("failures")) {
    const auto& fs = j["failures"];
    if (!fs.is_array()) bad(path, "failures", "must be an array");
    for (std::size_t i = 0; i < fs.size(); ++i) {
      const auto p = "failures[" + std::to_string(i) + "]";
      const auto& x = fs[i];
      if (!x.is_object()) bad(path, p, "must be an object");
      only_keys(path, p, x, {"kind", "robot", "connection", "place", "at_percent", "at_s"});
      Failure f;
      f.source = "scenario " + path + " " + p;
      if (!x.contains("kind")) bad(path, p + ".kind", "is required (block or break)");
      auto kind = string(path, p + ".kind", x["kind"]);
      if (kind == "block")
        f.kind = Failure::Kind::block;
      else if (kind == "break" || kind == "breakdown")
        f.kind = Failure::Kind::breakdown;
      else
        bad(path, p + ".kind", "must be block or break");
      int targets = static_cast<int>(x.contains("robot")) + static_cast<int>(x.contains("connection")) +
                    static_cast<int>(x.contains("place"));
      if (targets != 1) bad(path, p, "give exactly one of robot, connection, place");
      if (x.contains("robot")) {
        f.target = Failure::Target::robot;
        f.robot = string(path, p + ".robot", x["robot"]);
      } else if (x.contains("connection")) {
        f.target = Failure::Target::connection;
        const auto& c = x["connection"];
        if (!c.is_array() || c.size() != 2) bad(path, p + ".connection", "must be [from, to]");
        f.from = string(path, p + ".connection[0]", c[0]);
        f.to = string(path, p + ".connection[1]", c[1]);
      } else {
        f.target = Failure::Target::place;
        f.place = string(path, p + ".place", x["place"]);
      }
      if (x.contains("at_percent") == x.contains("at_s")) bad(path, p, "give exactly one of at_percent, at_s");
      if (x.contains("at_percent")) {
        f.percent = true;
        f.at = number(path, p + ".at_percent", x["at_percent"], 0, 100);
      } else {
        f.at = number(path, p + ".at_s", x["at_s"], 0, 1e7);
      }
      if (f.kind == Failure::Kind::breakdown && f.target != Failure::Target::robot)
        bad(path, p, "a breakdown names a robot");
      if (f.percent && f.target != Failure::Target::robot)
        bad(path, p + ".at_percent", "a percentage needs a robot (places and connections take at_s)");
      // marks it as already resolved for resolve_failures
      if (f.target != Failure::Target::robot) f.robot.clear();
      out.failures.push_back(std::move(f));
    }
  }
}

void resolve_failures(Options& opt, const WorldNames& world) {
  for (const auto& r : opt.robots)
    if (!contains(world.robots, r)) throw OptionError("--robots: the world has no robot '" + r + "'");
  for (const auto& [r, s] : opt.delays) {
    (void)s;
    if (!contains(world.robots, r)) throw OptionError("--delay: the world has no robot '" + r + "'");
  }
  auto has_connection = [&](const std::string& a, const std::string& b) {
    return std::any_of(world.connections.begin(), world.connections.end(), [&](const auto& c) {
      return (c.first == a && c.second == b) || (c.first == b && c.second == a);
    });
  };
  for (auto& f : opt.failures) {
    const bool from_flag = f.source.rfind("--", 0) == 0;
    if (from_flag) {
      const auto name = f.robot;
      if (contains(world.robots, name)) {
        f.target = Failure::Target::robot;
        f.place.clear();
      } else if (contains(world.places, name)) {
        f.target = Failure::Target::place;
        f.robot.clear();
      } else {
        // A-B: try every dash as the split (place names may contain dashes)
        bool found = false;
        for (auto d = name.find('-'); d != std::string::npos && !found; d = name.find('-', d + 1)) {
          auto a = name.substr(0, d), b = name.substr(d + 1);
          if (has_connection(a, b)) {
            f.target = Failure::Target::connection;
            f.from = a;
            f.to = b;
            found = true;
          }
        }
        if (!found)
          throw OptionError(f.source + ": '" + name + "' is no robot, place or connection (A-B) of the world");
        f.robot.clear();
        f.place.clear();
      }
      if (f.kind == Failure::Kind::breakdown && f.target != Failure::Target::robot)
        throw OptionError(f.source + ": a breakdown names a robot");
      if (f.percent && f.target != Failure::Target::robot)
        throw OptionError(f.source + ": a percentage needs a robot (give places and connections in sim seconds)");
    } else {
      if (f.target == Failure::Target::robot && !contains(world.robots, f.robot))
        throw OptionError(f.source + ": the world has no robot '" + f.robot + "'");
      if (f.target == Failure::Target::place && !contains(world.places, f.place))
        throw OptionError(f.source + ": the world has no place '" + f.place + "'");
      if (f.target == Failure::Target::connection && !has_connection(f.from, f.to))
        throw OptionError(f.source + ": the world has no connection " + f.from + "-" + f.to);
    }
    if (f.target == Failure::Target::robot && !opt.robots.empty() && !contains(opt.robots, f.robot))
      throw OptionError(f.source + ": robot '" + f.robot + "' is not simulated (see --robots)");
  }
}

}  // namespace fleetsim
