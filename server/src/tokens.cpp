#include <fleetd/server/tokens.hpp>

#include <fleetd/json/error.hpp>
#include <fleetd/json/limits.hpp>

#include <nlohmann/json.hpp>

#include <sys/stat.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace fleetd::server {

using nlohmann::json;

namespace {

void write_private(const std::string& path, const std::string& text) {
  const auto tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot write '" + tmp + "'");
    ::chmod(tmp.c_str(), 0600);
    out << text;
    out.flush();
    if (!out) throw std::runtime_error("cannot write '" + tmp + "'");
  }
  std::filesystem::rename(tmp, path);
}

}  // namespace

TokenRegistry::TokenRegistry(std::string path, const std::string& secret) : path_(std::move(path)) {
  json doc = json::object();
  if (std::ifstream in(path_, std::ios::binary); in) {
    std::ostringstream ss;
    ss << in.rdbuf();
    try {
      doc = fleetd::json::parse_document(ss.str());
    } catch (const fleetd::json::JsonError& e) {
      throw std::runtime_error("tokens file '" + path_ + "': " + e.what());
    }
    if (!doc.is_object()) throw std::runtime_error("tokens file '" + path_ + "': not a JSON object");
  }
  secret_in_file_ = secret.empty();
  secret_ = !secret.empty() ? secret : doc.value("secret", std::string{});
  const bool fresh = secret_.empty();
  if (fresh) secret_ = api::TokenStore::random_hex(32);
  store_ = std::make_unique<api::TokenStore>(secret_);
  if (doc.contains("tokens")) {
    if (!doc["tokens"].is_array()) throw std::runtime_error("tokens file '" + path_ + "': 'tokens' is not an array");
    for (const auto& t : doc["tokens"]) {
      api::TokenRecord r;
      try {
        r.name = t.at("name").get<std::string>();
        auto role = api::role_from_string(t.at("role").get<std::string>());
        if (!role) throw std::runtime_error("unknown role");
        r.role = *role;
        r.robot = t.value("robot", "");
        r.hash = t.at("hash").get<std::string>();
      } catch (const std::exception& e) {
        throw std::runtime_error("tokens file '" + path_ + "': a token entry is wrong: " + e.what());
      }
      store_->put(std::move(r));
    }
  }
  if (fresh && secret.empty()) save();
}

void TokenRegistry::save() const {
  json tokens = json::array();
  for (const auto& r : store_->records()) {
    json t = {{"name", r.name}, {"role", api::to_string(r.role)}, {"hash", r.hash}};
    if (!r.robot.empty()) t["robot"] = r.robot;
    tokens.push_back(t);
  }
  json doc = {{"tokens", tokens}};
  if (secret_in_file_) doc["secret"] = secret_;
  write_private(path_, doc.dump(2) + "\n");
}

std::string TokenRegistry::issue(const std::string& name, api::Role role, const std::string& robot) {
  auto token = store_->issue(name, role, robot);
  save();
  return token;
}

bool TokenRegistry::revoke(const std::string& name) {
  if (!store_->remove(name)) return false;
  save();
  return true;
}

std::string TokenRegistry::bootstrap() {
  if (!store_->empty()) return {};
  const auto token = issue("admin", api::Role::admin, "");
  const auto file = path_ + ".admin-token";
  write_private(file, token + "\n");
  return file;
}

}  // namespace fleetd::server
