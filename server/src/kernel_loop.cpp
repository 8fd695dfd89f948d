#include "kernel_loop.hpp"

#include <fleetd/core/error.hpp>
#include <fleetd/storage/error.hpp>

#include <nlohmann/json.hpp>

#include <spdlog/spdlog.h>

#include <pthread.h>

#include <algorithm>

namespace fleetd::server {

KernelLoop::KernelLoop(const core::Clock& clock) : clock_(clock) {}

core::DomainError KernelLoop::as_domain_error(const std::exception_ptr& e) {
  try {
    std::rethrow_exception(e);
  } catch (const core::DomainError& d) {
    // a new message, not a copy: libstdc++'s exception text is a shared, refcounted string
    return {d.kind(), d.code(), std::string(d.what()), d.field()};
  } catch (const storage::StoreError& x) {
    return {core::ErrorKind::unavailable, "storage_failed", std::string("the store failed: ") + x.what()};
  } catch (const nlohmann::json::exception& x) {
    return {core::ErrorKind::bad_input, "bad_field", x.what()};
  } catch (const std::exception& x) {
    return {core::ErrorKind::internal, "internal", x.what()};
  } catch (...) {
    return {core::ErrorKind::internal, "internal", "unknown exception"};
  }
}

KernelLoop::~KernelLoop() { stop(); }

void KernelLoop::start(UnitHooks hooks) {
  std::lock_guard lk(mu_);
  if (started_) return;
  hooks_ = std::move(hooks);
  started_ = true;
  stopping_ = false;
  thread_ = std::thread([this] {
    thread_id_ = std::this_thread::get_id();  // before anything runs on it: a task may ask on_loop_thread()
    pthread_setname_np(pthread_self(), "fleetd-kernel");
    run();
  });
}

void KernelLoop::stop() {
  {
    std::lock_guard lk(mu_);
    if (!started_ || stopping_) return;
    stopping_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable() && !on_loop_thread()) thread_.join();
}

bool KernelLoop::running() const {
  std::lock_guard lk(mu_);
  return started_ && !stopping_;
}

bool KernelLoop::post(Task task, Done done) { return enqueue({std::move(task), std::move(done), false}); }

bool KernelLoop::post_heavy(Task task, Done done) { return enqueue({std::move(task), std::move(done), true}); }

bool KernelLoop::enqueue(Item item) {
  {
    std::lock_guard lk(mu_);
    if (started_ && !stopping_) {
      queue_.push_back(std::move(item));
      if (queue_.size() == 1) cv_.notify_all();
      return true;
    }
  }
  if (item.done)
    item.done(std::make_exception_ptr(
        core::DomainError(core::ErrorKind::unavailable, "shutting_down", "fleetd is shutting down")));
  return false;
}

KernelLoop::TimerId KernelLoop::at(core::Clock::SteadyTime when, Task task) {
  std::lock_guard lk(mu_);
  const auto id = next_timer_++;
  const bool earliest = timers_.empty() || when < timers_.begin()->first;
  timers_.emplace(when, std::make_pair(id, std::move(task)));
  if (earliest) {
    ++wakes_;
    cv_.notify_all();
  }
  return id;
}

void KernelLoop::cancel(TimerId id) {
  std::lock_guard lk(mu_);
  for (auto it = timers_.begin(); it != timers_.end(); ++it)
    if (it->second.first == id) {
      timers_.erase(it);
      return;
    }
}

void KernelLoop::wake() {
  {
    std::lock_guard lk(mu_);
    ++wakes_;
  }
  cv_.notify_all();
}

std::uint64_t KernelLoop::batches() const {
  std::lock_guard lk(mu_);
  return batches_;
}

void KernelLoop::drain() {
  if (on_loop_thread()) return;
  std::promise<void> p;
  auto f = p.get_future();
  if (!post([] {}, [&p](const std::exception_ptr&) { p.set_value(); })) return;
  f.wait();
}

void KernelLoop::run() {
  std::unique_lock lk(mu_);
  while (true) {
    // due timers join the queue; otherwise wait for a task, a wake, or the next timer
    const auto seen = wakes_;
    auto due = [&] { return !timers_.empty() && timers_.begin()->first <= clock_.steady_now(); };
    auto ready = [&] { return stopping_ || !queue_.empty() || wakes_ != seen || due(); };
    if (!ready()) {
      if (!timers_.empty() && clock_.real()) {
        cv_.wait_until(lk, timers_.begin()->first, ready);
      } else {
        cv_.wait(lk, ready);
      }
    }
    if (stopping_ && queue_.empty()) break;
    std::vector<Item> items;
    items.swap(queue_);
    if (!stopping_) {
      const auto now = clock_.steady_now();
      while (!timers_.empty() && timers_.begin()->first <= now) {
        items.push_back({std::move(timers_.begin()->second.second), {}});
        timers_.erase(timers_.begin());
      }
    }
    if (items.empty()) continue;
    lk.unlock();
    run_items(items);
    lk.lock();
    ++batches_;
  }
  timers_.clear();
}

void KernelLoop::run_items(std::vector<Item>& items) {
  if (std::none_of(items.begin(), items.end(), [](const Item& i) { return i.heavy; })) return run_batch(items);
  std::vector<Item> light;
  for (auto& item : items) {
    if (!item.heavy) {
      light.push_back(std::move(item));
      continue;
    }
    if (!light.empty()) run_batch(light);
    light.clear();
    std::vector<Item> one;
    one.push_back(std::move(item));
    run_batch(one);
  }
  if (!light.empty()) run_batch(light);
}

void KernelLoop::run_batch(std::vector<Item>& items) {
  const auto started = clock_.steady_now();
  core::Clock::SteadyTime committing = started, committed = started;
  std::vector<std::exception_ptr> errors(items.size());
  std::exception_ptr commit_error;
  try {
    if (hooks_.begin) hooks_.begin();
  } catch (...) {
    commit_error = std::current_exception();
  }
  if (!commit_error) {
    for (std::size_t i = 0; i < items.size(); ++i) {
      auto undo = hooks_.checkpoint ? hooks_.checkpoint() : std::function<void()>{};
      try {
        items[i].task();
      } catch (...) {
        errors[i] = std::current_exception();
        if (undo) undo();
      }
    }
    committing = clock_.steady_now();
    try {
      if (hooks_.commit) hooks_.commit();
    } catch (...) {
      commit_error = std::current_exception();
      if (hooks_.rollback) hooks_.rollback();
    }
    committed = clock_.steady_now();
  }
  try {
    if (commit_error) {
      try {
        std::rethrow_exception(commit_error);
      } catch (const std::exception& e) {
        spdlog::error("a unit of work of {} tasks was not committed, and nothing of it is announced: {}", items.size(),
                      e.what());
      }
      if (hooks_.discard) hooks_.discard();
    } else if (hooks_.flush) {
      hooks_.flush();
    }
  } catch (const std::exception& e) {
    spdlog::error("announcing a unit of work failed: {}", e.what());
  }
  // a unit that holds the kernel long delays every REST call and robot frame behind it: say so
  if (clock_.real()) {
    const auto ms = [](auto d) { return std::chrono::duration<double, std::milli>(d).count(); };
    const auto now = clock_.steady_now();
    if (now - started > std::chrono::milliseconds(50))
      spdlog::info(
          "kernel: a unit of {} tasks took {:.1f} ms ({:.1f} running them, {:.1f} committing, {:.1f} announcing)",
          items.size(), ms(now - started), ms(committing - started), ms(committed - committing), ms(now - committed));
  }
  for (std::size_t i = 0; i < items.size(); ++i) {
    if (!items[i].done) continue;
    auto e = errors[i] ? errors[i] : commit_error;
    if (e && !errors[i]) {
      // the caller's task succeeded but nothing of it is stored: say so in the domain's terms
      std::string why = "storage failed";
      try {
        std::rethrow_exception(e);
      } catch (const std::exception& x) {
        why = x.what();
      } catch (...) {}
      e = std::make_exception_ptr(
          core::DomainError(core::ErrorKind::unavailable, "storage_failed", "the change was not stored: " + why));
    }
    items[i].done(e);
  }
}

}  // namespace fleetd::server
