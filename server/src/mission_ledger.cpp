#include "mission_ledger.hpp"

namespace fleetd::server {

void MissionLedger::set(const std::string& id, std::string_view status, const std::string& reason) {
  const auto old = this->status(id);
  if (!old.empty()) --counts_[old];
  ++counts_[std::string(status)];
  ++version_;
  store_.update_mission_status(id, status, reason);
  cache_[id] = std::string(status);
  nlohmann::json d = {{"mission", id}, {"status", status}};
  if (!reason.empty()) d["reason"] = reason;
  bus_.publish(EventKind::mission_status, std::move(d));
  metrics_.mission_status(status);
}

void MissionLedger::load_counts() {
  counts_.clear();
  for (auto s : {status::queued, status::planning, status::planned, status::executing, status::completed,
                 status::failed, status::cancelled}) {
    storage::MissionFilter f;
    f.status = std::string(s);
    counts_[std::string(s)] = store_.list_missions(f, 1, 0).total;
  }
  ++version_;
}

void MissionLedger::added(const std::string& id) {
  remember(id, std::string(status::queued));
  ++counts_[std::string(status::queued)];
  ++version_;
}

std::string MissionLedger::status(const std::string& id) {
  if (auto it = cache_.find(id); it != cache_.end()) return it->second;
  auto m = store_.get_mission(id);
  return m ? m->status : std::string();
}

}  // namespace fleetd::server
