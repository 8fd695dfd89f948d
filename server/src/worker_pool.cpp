#include <fleetd/server/worker_pool.hpp>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstring>
#include <exception>
#include <memory>
#include <string>

#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

namespace fleetd::server {
namespace {

// On the calling thread: its name; SCHED_BATCH when asked (the scheduler then treats it as CPU-bound and
// does not let it preempt a thread that wakes up: the wake-up latency of the others improves, its share of
// CPU does not shrink); with nice > 0 a lower priority too, which does shrink its share. Only lowers
// priority, which needs no privilege.
void set_up_thread(const std::string& name, const ThreadPriority& prio) {
  pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());  // the kernel keeps 15 characters
  static std::atomic<bool> warned{false};
  if (prio.batch) {
    sched_param param{};
    param.sched_priority = 0;
    if (const int e = pthread_setschedparam(pthread_self(), SCHED_BATCH, &param); e != 0 && !warned.exchange(true))
      spdlog::warn("planning threads: SCHED_BATCH refused ({}); they keep the default scheduling class",
                   std::strerror(e));
  }
  if (prio.nice <= 0) return;
  // relative to the thread's inherited nice (the daemon may itself run under nice): always a lowering
  const auto tid = static_cast<id_t>(::syscall(SYS_gettid));
  errno = 0;
  const int inherited = ::getpriority(PRIO_PROCESS, tid);
  const int target = std::min(19, (errno == 0 ? inherited : 0) + prio.nice);
  if (::setpriority(PRIO_PROCESS, tid, target) != 0 && !warned.exchange(true))
    spdlog::warn("planning threads: nice {} refused ({}); they plan at the I/O threads' priority", target,
                 std::strerror(errno));
}

}  // namespace

NormalSchedulingScope::NormalSchedulingScope() {
  int policy = 0;
  sched_param param{};
  if (pthread_getschedparam(pthread_self(), &policy, &param) != 0 || policy != SCHED_BATCH) return;
  param.sched_priority = 0;
  if (pthread_setschedparam(pthread_self(), SCHED_OTHER, &param) == 0) policy_ = policy;
}

NormalSchedulingScope::~NormalSchedulingScope() {
  if (policy_ < 0) return;
  sched_param param{};
  param.sched_priority = 0;
  (void)pthread_setschedparam(pthread_self(), policy_, &param);
}

WorkerPool::WorkerPool(std::size_t threads, ThreadPriority priority, const char* name) : priority_(priority) {
  if (threads == 0) threads = 1;
  threads_.reserve(threads);
  for (std::size_t i = 0; i < threads; ++i)
    threads_.emplace_back([this, n = std::string(name) + "-" + std::to_string(i)] {
      set_up_thread(n, priority_);
      loop();
    });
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
