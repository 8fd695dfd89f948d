// A fixed pool of worker threads and the core::Executor over it. run_all() lets the calling thread work
// through the batch too, so a job that itself calls run_all() (a planning round fanning out its groups'
// fine plans) never deadlocks, however small the pool.
#pragma once

#include <fleetd/core/planner.hpp>

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace fleetd::server {

class WorkerPool {
 public:
  /// `nice` above 0 lowers the threads' priority by that much (Linux: the nice value is per thread; the
  /// result is capped at 19) and puts them in
  /// SCHED_BATCH, so their long CPU-bound jobs yield the cores to latency-bound threads. Threads are named
  /// "<name>-<i>" (top -H, gdb). A refusal by the system is logged once and ignored.
  explicit WorkerPool(std::size_t threads, int nice = 0, const char* name = "fleetd-plan");
  ~WorkerPool();  // stop(): queued jobs are still run
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  /// Queues a job. Returns false once stop() has begun (the job is not run).
  bool submit(std::function<void()> job);
  /// Runs every queued job, then joins the threads. Idempotent.
  void stop();
  [[nodiscard]] std::size_t size() const { return threads_.size(); }
  [[nodiscard]] std::size_t queued() const;

 private:
  void loop();
  int nice_ = 0;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

/// core::Executor over a WorkerPool. The first exception a job throws is rethrown by run_all() after every
/// job has finished.
class PoolExecutor final : public core::Executor {
 public:
  explicit PoolExecutor(WorkerPool& pool) : pool_(pool) {}
  void run_all(std::vector<std::function<void()>>& jobs) override;

 private:
  WorkerPool& pool_;
};

}  // namespace fleetd::server
