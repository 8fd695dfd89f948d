// Mission intake: a submission is checked (the mission format, the names it uses), given server ids when
// the client gave none, and handed to the group commit, which stores every submission waiting in one
// transaction and answers each only once that commit is durable. Runs on the I/O threads, not on the
// kernel: a submission waits for the store, never for the fleet. What is stored is then handed to the
// kernel (`stored`), which queues it for planning and announces it.
#pragma once

#include <fleetd/core/clock.hpp>
#include <fleetd/core/mission.hpp>
#include <fleetd/core/world.hpp>
#include <fleetd/storage/records.hpp>
#include <fleetd/storage/store.hpp>

#include <cstdint>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <random>
#include <set>
#include <string>
#include <vector>

namespace fleetd::server {

/// Server-chosen mission ids: "m-" + the time in ms (11 hex digits) + a 5-hex-digit sequence that starts at
/// a random point each millisecond. Time first, so that ids sort in creation order and the primary-key index
/// grows at its right edge; the sequence makes the ids of one process unique, and two processes in the same
/// millisecond unlikely to meet. A client's ids share the namespace; the primary key is the backstop.
class MissionIds {
 public:
  MissionIds(const core::Clock& clock, std::uint64_t seed) : clock_(clock), gen_(seed) {}
  std::string next();

 private:
  const core::Clock& clock_;
  std::mutex mu_;
  std::mt19937_64 gen_;
  unsigned long long last_ms_ = 0, seq_ = 0;
};

class MissionIntake {
 public:
  using Done = std::function<void(std::vector<storage::MissionRecord>, std::exception_ptr)>;
  /// The kernel's side: queue the stored records for planning and announce them (their events' seqs).
  using Stored = std::function<void(std::vector<storage::MissionRecord>, std::vector<std::int64_t> seqs)>;
  using Names = std::function<std::shared_ptr<const core::World>()>;

  MissionIntake(storage::Store& store, const core::Clock& clock, std::uint64_t id_seed, Names names, Stored stored)
      : store_(store), clock_(clock), ids_(clock, id_seed), names_(std::move(names)), stored_(std::move(stored)) {}

  /// Checks now (throws core::DomainError bad_input / conflict / unavailable before queueing anything), then
  /// queues the submission for the group commit: `done` is called once it is durable. With `later`, the
  /// commit runs there, shared with the submissions that arrive before it runs; without, at once.
  void submit(core::MissionSubmission submission, Done done,
              const std::function<void(std::function<void()>)>& later = {});
  /// Stores everything queued in one commit and answers each submission.
  void flush();

  /// Submissions are taken (from start until stop).
  void open(bool taking);

 private:
  struct Submission {
    std::vector<storage::MissionRecord> records;
    Done done;
  };
  std::vector<std::exception_ptr> commit(std::vector<Submission>& take);

  storage::Store& store_;
  const core::Clock& clock_;
  MissionIds ids_;
  Names names_;
  Stored stored_;

  std::mutex commit_order_mu_;  // held by a flush while it stores and hands over (flushes in seq order)
  std::mutex mu_;               // guards what follows
  std::vector<Submission> queue_;
  bool taking_ = false;
  std::set<std::string> pending_ids_;  // queued for the commit, not yet stored (a second use of one: 409)
};

}  // namespace fleetd::server
