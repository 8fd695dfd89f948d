#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>

#include <algorithm>
#include <functional>
#include <unordered_set>
#include <vector>

namespace fleetd::json {

using nlohmann::json;

std::size_t nesting_depth(std::string_view text, std::size_t stop_at) {
  std::size_t depth = 0, deepest = 0;
  bool in_string = false, escaped = false;
  for (char c : text) {
    if (in_string) {
      if (escaped) {
        escaped = false;
      } else if (c == '\\') {
        escaped = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    switch (c) {
      case '"': in_string = true; break;
      case '[':
      case '{':
        if (++depth > deepest && (deepest = depth) > stop_at) return deepest;
        break;
      case ']':
      case '}':
        if (depth > 0) --depth;
        break;
      default: break;
    }
  }
  return deepest;
}

namespace {

std::string join(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : path + "." + std::string(key);
}

/// Tracks where the parser is, so that a key given twice in one object is reported with its path: a repeated
/// "distance" would otherwise silently replace the first one. The path is built only for the error, and the
/// depth is bounded before parsing, so this is linear in the document.
class DuplicateKeys {
 public:
  bool operator()(int /*depth*/, json::parse_event_t event, json& parsed) {
    using E = json::parse_event_t;
    switch (event) {
      case E::object_start: stack_.push_back({true, {}, 0, {}, {}}); break;
      case E::array_start: stack_.push_back({false, {}, 0, {}, {}}); break;
      case E::key: {
        auto& f = stack_.back();
        f.key = parsed.get<std::string>();
        if (!f.insert(f.key)) {
          JsonError e(path(), code::duplicate_key, "the key '" + f.key + "' appears twice in one object");
          throw e;
        }
        break;
      }
      case E::object_end:
      case E::array_end:
        if (!stack_.empty()) stack_.pop_back();
        element_done();
        break;
      case E::value: element_done(); break;
    }
    return true;
  }

 private:
  struct Frame {
    bool object;
    std::string key;                       // object: the current key
    std::size_t index;                     // array: the current element
    std::vector<std::string> few;          // the keys seen, while there are few of them
    std::unordered_set<std::string> many;  // and once there are many (an object of 10^5 keys stays linear)
    bool insert(const std::string& k) {
      if (many.empty()) {
        if (std::find(few.begin(), few.end(), k) != few.end()) return false;
        few.push_back(k);
        if (few.size() > 16) {
          many.insert(few.begin(), few.end());
          few.clear();
        }
        return true;
      }
      return many.insert(k).second;
    }
  };
  void element_done() {
    if (!stack_.empty() && !stack_.back().object) ++stack_.back().index;
  }
  std::string path() const {
    std::string p;
    for (const auto& f : stack_) p = f.object ? join(p, f.key) : p + "[" + std::to_string(f.index) + "]";
    return p;
  }
  std::vector<Frame> stack_;
};

JsonError malformed(std::string_view text, std::size_t offset, std::string what) {
  offset = std::min(offset, text.size());
  const std::size_t line =
      1 + static_cast<std::size_t>(std::count(text.begin(), text.begin() + static_cast<std::ptrdiff_t>(offset), '\n'));
  if (auto p = what.find("parse error"); p != std::string::npos) what = what.substr(p);
  JsonError err({}, code::malformed_json,
                "malformed JSON at byte " + std::to_string(offset) + " (line " + std::to_string(line) + "): " + what);
  err.byte_offset = offset;
  err.line = line;
  return err;
}

}  // namespace

json parse_document(std::string_view text) {
  if (const auto d = nesting_depth(text); d > limits::max_depth)
    throw JsonError({}, code::too_deep,
                    "the document nests arrays and objects more than " + std::to_string(limits::max_depth) + " deep");
  try {
    DuplicateKeys keys;
    return json::parse(text.begin(), text.end(), std::ref(keys));
  } catch (const json::parse_error& e) {
    // nlohmann counts the byte it stopped at from 1; report a 0-based offset and a 1-based line
    throw malformed(text, e.byte > 0 ? e.byte - 1 : 0, e.what());
  } catch (const json::exception& e) {
    // out_of_range 406: a number such as 1e999 that no double holds
    std::string what = e.what();
    if (auto p = what.find("] "); p != std::string::npos) what = what.substr(p + 2);
    throw JsonError({}, code::malformed_json, "malformed JSON: " + what);
  }
}

std::string name_problem(std::string_view name) {
  if (name.size() > limits::max_name_length)
    return "is " + std::to_string(name.size()) + " bytes long; an id has at most " +
           std::to_string(limits::max_name_length);
  for (std::size_t i = 0; i < name.size(); ++i) {
    const auto c = static_cast<unsigned char>(name[i]);
    if (c < 0x20 || c == 0x7f) return "has a control character at byte " + std::to_string(i);
    if (c == ' ' || c == '/' || c == '\\' || c == '?' || c == '#' || c == '%')
      return std::string("has '") + static_cast<char>(c) + "' at byte " + std::to_string(i) +
             "; an id may not contain a space or any of / \\ ? # %";
  }
  return {};
}

}  // namespace fleetd::json
