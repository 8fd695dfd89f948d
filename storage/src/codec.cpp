#include "codec.hpp"

#include <fleetd/storage/sqlite.hpp>

#include <nlohmann/json.hpp>

#include <algorithm>

namespace fleetd::storage::codec {

using nlohmann::json;

namespace {

// A column that does not parse means the database was edited by hand or by a broken build: say which.
json parse(std::string_view text, std::string_view what) {
  try {
    return json::parse(text);
  } catch (const json::exception& e) {
    throw Error(0, "stored " + std::string(what) + " is not valid JSON: " + e.what());
  }
}

template <class F>
auto read(std::string_view what, F&& f) {
  try {
    return f();
  } catch (const json::exception& e) {
    throw Error(0, "stored " + std::string(what) + " has an unexpected shape: " + e.what());
  }
}

}  // namespace

namespace {

/// Appends `s` as a JSON string. Names are plain ASCII nearly always and go in as they are; anything else
/// (quotes, control characters, non-ASCII) goes through nlohmann, which escapes and checks UTF-8.
void append_quoted(std::string& out, std::string_view s) {
  const bool plain = std::all_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u >= 0x20 && u < 0x80 && c != '"' && c != '\\';
  });
  if (plain) {
    out += '"';
    out += s;
    out += '"';
  } else {
    out += json(std::string(s)).dump(-1, ' ', false, json::error_handler_t::replace);
  }
}

}  // namespace

std::string mission_to_json(const core::MissionSpec& m) {
  // id and type always, every other field unless it has the value mission_from_json defaults it to: the
  // round trip stays exact, and a row is half as long (a 1 KiB page holds twice as many missions). Written
  // straight into the string, keys in the order nlohmann's std::map would give: this runs for every
  // submission, and building a json value to dump it cost more than the insert's own SQLite work.
  std::string out;
  out.reserve(96 + m.places.size() * 24);
  out += '{';
  auto key = [&out](const char* k) {
    if (out.size() > 1) out += ',';
    out += '"';
    out += k;
    out += "\":";
  };
  auto text = [&](const char* k, const std::string& v) {
    if (v.empty()) return;
    key(k);
    append_quoted(out, v);
  };
  if (m.duration_ms != 0) {
    key("duration_ms");
    out += std::to_string(m.duration_ms);
  }
  text("from", m.from);
  key("id");
  append_quoted(out, m.id);
  text("object", m.object);
  text("place", m.place);
  if (!m.places.empty()) {
    key("places");
    out += '[';
    for (std::size_t i = 0; i < m.places.size(); ++i) {
      if (i) out += ',';
      append_quoted(out, m.places[i]);
    }
    out += ']';
  }
  if (m.priority != 0) {
    key("priority");
    out += std::to_string(m.priority);
  }
  text("robot", m.robot);
  if (m.rounds != 1) {
    key("rounds");
    out += std::to_string(m.rounds);
  }
  text("target", m.target);
  text("to", m.to);
  key("type");
  append_quoted(out, core::to_string(m.type));
  out += '}';
  return out;
}

core::MissionSpec mission_from_json(std::string_view text) {
  const json j = parse(text, "mission spec");
  return read("mission spec", [&] {
    core::MissionSpec m;
    m.id = j.at("id").get<std::string>();
    const auto type = j.at("type").get<std::string>();
    auto t = core::mission_type_from_string(type);
    if (!t) throw Error(0, "stored mission " + m.id + " has unknown type '" + type + "'");
    m.type = *t;
    m.robot = j.value("robot", "");
    m.priority = j.value("priority", 0);
    m.object = j.value("object", "");
    m.target = j.value("target", "");
    m.from = j.value("from", "");
    m.to = j.value("to", "");
    m.place = j.value("place", "");
    m.duration_ms = j.value("duration_ms", core::Millis{0});
    m.places = j.value("places", std::vector<std::string>{});
    m.rounds = j.value("rounds", 1);
    return m;
  });
}

std::string strings_to_json(const std::vector<std::string>& v) { return json(v).dump(); }
std::vector<std::string> strings_from_json(std::string_view text) {
  const json j = parse(text, "list of names");
  return read("list of names", [&] { return j.get<std::vector<std::string>>(); });
}

std::string groups_to_json(const std::vector<std::vector<std::string>>& groups) { return json(groups).dump(); }
std::vector<std::vector<std::string>> groups_from_json(std::string_view text) {
  const json j = parse(text, "robot groups");
  return read("robot groups", [&] { return j.get<std::vector<std::vector<std::string>>>(); });
}

std::string stats_to_json(const core::PlanStats& s) {
  // nlohmann writes doubles in the shortest form that reads back to the same bits.
  json j{{"places_coarse", s.places_coarse},
         {"places_fine", s.places_fine},
         {"makespan_ms", s.makespan},
         {"total_duration_ms", s.total_duration},
         {"lower_bound_ms", s.assignment_solo},  // the old name of assignment_solo_ms, kept for readers
         {"assignment_solo_ms", s.assignment_solo},
         {"true_lower_bound_ms", s.true_lower_bound},
         {"true_lower_bound_exact", s.true_lower_bound_exact},
         {"fleet_bound_ms", s.fleet_bound},
         {"fine_expansions", s.fine_expansions},
         {"merge_rounds", s.merge_rounds},
         {"times_ms",
          {{"goals", s.times.goals_ms},
           {"allocation", s.times.allocation_ms},
           {"coarse", s.times.coarse_ms},
           {"grouping", s.times.grouping_ms},
           {"fine", s.times.fine_ms},
           {"merge", s.times.merge_ms},
           {"total", s.times.total_ms}}}};
  return j.dump();
}

core::PlanStats stats_from_json(std::string_view text) {
  const json j = parse(text, "plan stats");
  return read("plan stats", [&] {
    core::PlanStats s;
    s.places_coarse = j.value("places_coarse", std::size_t{0});
    s.places_fine = j.value("places_fine", std::size_t{0});
    s.makespan = j.value("makespan_ms", core::Millis{0});
    s.total_duration = j.value("total_duration_ms", core::Millis{0});
    s.assignment_solo = j.value("assignment_solo_ms", j.value("lower_bound_ms", core::Millis{0}));
    s.true_lower_bound = j.value("true_lower_bound_ms", core::Millis{0});
    s.true_lower_bound_exact = j.value("true_lower_bound_exact", false);
    s.fleet_bound = j.value("fleet_bound_ms", core::Millis{0});
    s.fine_expansions = j.value("fine_expansions", std::size_t{0});
    s.merge_rounds = j.value("merge_rounds", std::size_t{0});
    if (auto it = j.find("times_ms"); it != j.end()) {
      const json& t = *it;
      s.times.goals_ms = t.value("goals", 0.0);
      s.times.allocation_ms = t.value("allocation", 0.0);
      s.times.coarse_ms = t.value("coarse", 0.0);
      s.times.grouping_ms = t.value("grouping", 0.0);
      s.times.fine_ms = t.value("fine", 0.0);
      s.times.merge_ms = t.value("merge", 0.0);
      s.times.total_ms = t.value("total", 0.0);
    }
    return s;
  });
}

std::string failures_to_json(const std::vector<core::MissionFailure>& f) {
  json j = json::array();
  for (const auto& x : f)
    j.push_back({{"mission", x.mission}, {"reason", x.reason}, {"cause", core::to_string(x.cause)}});
  return j.dump();
}

std::vector<core::MissionFailure> failures_from_json(std::string_view text) {
  const json j = parse(text, "plan failures");
  return read("plan failures", [&] {
    std::vector<core::MissionFailure> out;
    for (const auto& x : j) {
      // plans stored before the cause was kept: not proven impossible, the weakest claim
      auto cause = x.contains("cause") ? core::failure_cause_from_string(x.at("cause").get<std::string>())
                                       : std::optional<core::FailureCause>(core::FailureCause::no_route);
      if (!cause)
        throw Error(0, "stored plan failures name an unknown cause '" + x.at("cause").get<std::string>() + "'");
      out.push_back({x.at("mission").get<std::string>(), x.at("reason").get<std::string>(), "", *cause});
    }
    return out;
  });
}

}  // namespace fleetd::storage::codec
