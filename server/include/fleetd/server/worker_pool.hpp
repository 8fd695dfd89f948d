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

/// How a pool's threads are scheduled (Linux; per thread). `batch`: SCHED_BATCH, so long CPU-bound jobs do
/// not delay the wake-ups of latency-bound threads. `nice` above 0: that much lower priority (capped at 19),
/// a smaller share of busy cores. A refusal by the system is logged once and ignored.
struct ThreadPriority {
  int nice = 0;
  bool batch = false;
};

/// While it lives, the calling thread is scheduled as the I/O and kernel threads are (SCHED_OTHER), then as
/// before. For a pool job that takes a lock the kernel waits for (staging a plan: Store::stage_plan): held by
/// a SCHED_BATCH thread that other threads push off the core, the lock would keep the kernel waiting.
class NormalSchedulingScope {
 public:
  NormalSchedulingScope();
  ~NormalSchedulingScope();
  NormalSchedulingScope(const NormalSchedulingScope&) = delete;
  NormalSchedulingScope& operator=(const NormalSchedulingScope&) = delete;

 private:
  int policy_ = -1;  // the thread's policy before, if it was changed
};

class WorkerPool {
 public:
  /// Threads are named "<name>-<i>" (top -H, gdb, perf).
  explicit WorkerPool(std::size_t threads, ThreadPriority priority = {}, const char* name = "fleetd-plan");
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
  ThreadPriority priority_;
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
