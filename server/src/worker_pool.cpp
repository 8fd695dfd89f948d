#include <fleetd/server/worker_pool.hpp>

#include <atomic>
#include <exception>
#include <memory>

namespace fleetd::server {

WorkerPool::WorkerPool(std::size_t threads) {
  if (threads == 0) threads = 1;
  threads_.reserve(threads);
  for (std::size_t i = 0; i < threads; ++i) threads_.emplace_back([this] { loop(); });
}

WorkerPool::~WorkerPool() { stop(); }

bool WorkerPool::submit(std::function<void()> job) {
  {
    std::lock_guard lk(mu_);
    if (stopping_) return false;
    jobs_.push_back(std::move(job));
  }
  cv_.notify_one();
  return true;
}

void WorkerPool::stop() {
  {
    std::lock_guard lk(mu_);
    if (stopping_ && threads_.empty()) return;
    stopping_ = true;
  }
  cv_.notify_all();
  for (auto& t : threads_)
    if (t.joinable() && t.get_id() != std::this_thread::get_id()) t.join();
  threads_.clear();
}

std::size_t WorkerPool::queued() const {
  std::lock_guard lk(mu_);
  return jobs_.size();
}

void WorkerPool::loop() {
  for (;;) {
    std::function<void()> job;
    {
      std::unique_lock lk(mu_);
      cv_.wait(lk, [&] { return stopping_ || !jobs_.empty(); });
      if (jobs_.empty()) return;  // stopping and drained
      job = std::move(jobs_.front());
      jobs_.pop_front();
    }
    job();
  }
}

void PoolExecutor::run_all(std::vector<std::function<void()>>& jobs) {
  if (jobs.empty()) return;
  struct Batch {
    std::vector<std::function<void()>>* jobs;  // valid while done < n: the caller waits for that
    std::size_t n = 0;                         // helpers that start late read this, never *jobs
    std::atomic<std::size_t> next{0};
    std::size_t done = 0;
    std::exception_ptr error;
    std::mutex mu;
    std::condition_variable cv;
    // claim jobs until none is left; returns when this thread can claim no more
    void work() {
      for (;;) {
        auto i = next.fetch_add(1);
        if (i >= n) return;
        std::exception_ptr e;
        try {
          (*jobs)[i]();
        } catch (...) {
          e = std::current_exception();
        }
        std::lock_guard lk(mu);
        if (e && !error) error = e;
        if (++done == n) cv.notify_all();
      }
    }
  };
  auto batch = std::make_shared<Batch>();
  batch->jobs = &jobs;
  batch->n = jobs.size();
  // helpers: at most one per pool thread, and none for the job the caller takes itself
  auto helpers = std::min(jobs.size() - 1, pool_.size());
  for (std::size_t h = 0; h < helpers; ++h) pool_.submit([batch] { batch->work(); });
  batch->work();
  std::unique_lock lk(batch->mu);
  batch->cv.wait(lk, [&] { return batch->done == batch->n; });
  if (batch->error) std::rethrow_exception(batch->error);
}

}  // namespace fleetd::server
