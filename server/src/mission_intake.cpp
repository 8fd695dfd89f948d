#include "mission_intake.hpp"

#include <fleetd/core/error.hpp>

#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdio>
#include <set>

namespace fleetd::server {

using core::DomainError;
using core::ErrorKind;
using nlohmann::json;

std::string MissionIds::next() {
  const auto now = static_cast<unsigned long long>(clock_.system_ms());
  std::lock_guard lk(mu_);
  if (now > last_ms_) {
    last_ms_ = now;
    seq_ = gen_() & 0x7ffffULL;      // the lower half: at least half a million ids left in this millisecond
  } else if (++seq_ > 0xfffffULL) {  // the clock went back, or a million ids in a millisecond: borrow the next
    ++last_ms_;
    seq_ = 0;
  }
  char buf[32];
  std::snprintf(buf, sizeof buf, "m-%011llx%05llx", last_ms_ & 0xfffffffffffULL, seq_);
  return buf;
}

void MissionIntake::open(bool taking) {
  std::lock_guard lk(mu_);
  taking_ = taking;
}

void MissionIntake::submit(core::MissionSubmission submission, Done done,
                           const std::function<void(std::function<void()>)>& later) {
  auto& specs = submission.missions;
  if (specs.empty()) throw DomainError(ErrorKind::bad_input, "bad_value", "no mission in the request", "missions");
  const bool batch = submission.listed;
  auto path = [&](std::size_t i, const std::string& f) {
    return batch ? "missions[" + std::to_string(i) + "]." + f : f;
  };
  // ids are the server's when the client gives none (the format's default m1, m2... would collide)
  std::set<std::string> ours;  // ids given here: new, so the store need not be asked
  for (auto& m : specs)
    if (m.id.empty()) m.id = *ours.insert(ids_.next()).first;

  // names that do not exist in the world are the client's mistake: refuse them now, field by field
  // (availability -- a robot out of service, no charger -- is for planning to weigh)
  auto names = names_();
  if (!names) throw DomainError(ErrorKind::conflict, "no_world", "the world is empty or not plannable: load one first");
  auto d = core::decompose(*names, specs);
  for (const auto& f : d.failures) {
    if (f.field.empty()) continue;
    std::size_t i = 0;
    while (i < specs.size() && specs[i].id != f.mission) ++i;
    throw DomainError(ErrorKind::bad_input, "bad_reference", "mission '" + f.mission + "': " + f.reason,
                      path(i, f.field));
  }
  // a client's own ids: taken by a stored mission? (asked before the lock: the store has its own)
  std::vector<bool> stored(specs.size(), false);
  {
    std::vector<std::string> theirs;
    std::vector<std::size_t> at;
    for (std::size_t i = 0; i < specs.size(); ++i)
      if (!ours.count(specs[i].id)) {
        theirs.push_back(specs[i].id);
        at.push_back(i);
      }
    if (!theirs.empty()) {
      const auto found = store_.missions_exist(theirs);
      for (std::size_t k = 0; k < at.size() && k < found.size(); ++k) stored[at[k]] = found[k];
    }
  }

  Submission sub;
  const auto now = clock_.system_ms();
  bool first = false;
  {
    std::lock_guard lk(mu_);
    if (!taking_) throw DomainError(ErrorKind::unavailable, "shutting_down", "fleetd is shutting down");
    std::set<std::string_view> seen;
    for (std::size_t i = 0; i < specs.size(); ++i) {
      const bool twice = !seen.insert(specs[i].id).second;
      if (twice || pending_ids_.count(specs[i].id) || stored[i])
        throw DomainError(ErrorKind::conflict, "duplicate_id", "a mission with id '" + specs[i].id + "' exists already",
                          path(i, "id"));
    }
    for (auto& s : specs) {
      storage::MissionRecord r;
      r.spec = std::move(s);
      r.created_at_ms = r.updated_at_ms = now;
      pending_ids_.insert(r.spec.id);
      sub.records.push_back(std::move(r));
    }
    sub.done = std::move(done);
    first = queue_.empty();
    queue_.push_back(std::move(sub));
  }
  // one flush per batch: the first submission schedules it behind the requests already read, the rest join
  // the queue before it runs
  if (first) {
    if (later) {
      later([this] { flush(); });
    } else {
      flush();
    }
  }
}

void MissionIntake::flush() {
  std::vector<Submission> take;
  std::vector<std::exception_ptr> errors;
  {
    std::lock_guard order(commit_order_mu_);  // flushes store and hand over in turn, in seq order
    {
      std::lock_guard lk(mu_);
      take.swap(queue_);
    }
    if (take.empty()) return;
    errors = commit(take);
  }
  for (std::size_t i = 0; i < take.size(); ++i) {
    if (errors[i]) {
      bool input = false;
      try {
        std::rethrow_exception(errors[i]);
      } catch (const DomainError& e) {
        input = e.kind() == ErrorKind::conflict || e.kind() == ErrorKind::bad_input;
        spdlog::log(input ? spdlog::level::info : spdlog::level::err, "mission submission not stored: {}", e.what());
      } catch (const std::exception& e) {
        spdlog::error("mission submission not stored: {}", e.what());
      } catch (...) {
        spdlog::error("mission submission not stored");
      }
      take[i].done({}, errors[i]);
    } else {
      take[i].done(std::move(take[i].records), nullptr);
    }
  }
}

std::vector<std::exception_ptr> MissionIntake::commit(std::vector<Submission>& take) {
  std::vector<std::exception_ptr> errors(take.size());
  std::vector<std::vector<std::int64_t>> seqs(take.size());
  try {
    storage::Store::UnitOfWork unit(store_);
    for (std::size_t i = 0; i < take.size(); ++i) {
      std::vector<storage::NewEvent> events;
      for (const auto& r : take[i].records) {
        // the text json{{"mission", id}, {"status", "queued"}}.dump() gives, without building the value
        events.push_back(
            {"mission_status", "{\"mission\":" + json(r.spec.id).dump(-1, ' ', false, json::error_handler_t::replace) +
                                   ",\"status\":\"queued\"}"});
      }
      try {
        seqs[i] = store_.insert_missions(take[i].records, events);  // all or nothing, on its own
      } catch (const storage::StoreError& e) {
        errors[i] = e.is_constraint() ? std::make_exception_ptr(DomainError(ErrorKind::conflict, "conflict", e.what()))
                                      : std::current_exception();
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
    unit.commit();  // durable from here
  } catch (...) {
    // the commit failed: nothing of the batch is stored, and every submission in it says so
    for (auto& e : errors)
      if (!e) e = std::current_exception();
  }
  std::vector<storage::MissionRecord> all;
  std::vector<std::int64_t> all_seqs;
  {
    std::lock_guard lk(mu_);
    for (std::size_t i = 0; i < take.size(); ++i) {
      for (const auto& r : take[i].records) pending_ids_.erase(r.spec.id);
      if (errors[i]) continue;
      for (std::size_t k = 0; k < take[i].records.size(); ++k) {
        all.push_back(take[i].records[k]);
        all_seqs.push_back(k < seqs[i].size() ? seqs[i][k] : 0);
      }
    }
  }
  if (!all.empty()) stored_(std::move(all), std::move(all_seqs));
  return errors;
}

}  // namespace fleetd::server
