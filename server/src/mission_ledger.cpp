#include "mission_ledger.hpp"

namespace fleetd::server {

void MissionLedger::set(const std::string& id, std::string_view status, const std::string& reason) {
  store_.update_mission_status(id, status, reason);
  cache_[id] = std::string(status);
  nlohmann::json d = {{"mission", id}, {"status", status}};
  if (!reason.empty()) d["reason"] = reason;
  bus_.publish(EventKind::mission_status, std::move(d));
  metrics_.mission_status(status);
}

std::string MissionLedger::status(const std::string& id) {
  if (auto it = cache_.find(id); it != cache_.end()) return it->second;
  auto m = store_.get_mission(id);
  return m ? m->status : std::string();
}

}  // namespace fleetd::server
