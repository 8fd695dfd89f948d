// The kernel's executor: one thread that runs every change of the fleet's state, one batch of tasks at a
// time, each batch inside one unit of work. Nothing else touches the components' state, so they need no
// locks; CPU work (planning) goes to the worker pool and posts its result back here.
//
//   take the queued tasks (and the timers that are due)
//   begin the unit of work
//   run each task; a task that throws has what it queued for the outside forgotten, and its caller is told
//   commit; then flush the outbox (robot frames, operator events) -- or, if the commit failed, drop it
//   tell each task's caller how it ended (its own error, the commit's error, or success)
//
// Timers run on the same thread, from the injected clock: with a FakeClock they fire when a test moves it.
//
// A long task (putting a 1,000-robot plan in effect: its ~120,000 rows and its graph are made on the pool
// first, and the unit still takes 10-20 ms) is posted with post_heavy: it runs in a unit of its own, after the tasks before it have committed, and
// before it starts the before_heavy hook publishes what reads may answer meanwhile (the state as of then,
// all of it committed). call_unless_heavy answers from that instead of waiting for such a unit.
#pragma once

#include <fleetd/core/clock.hpp>
#include <fleetd/core/error.hpp>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

namespace fleetd::server {

class KernelLoop {
 public:
  using Task = std::function<void()>;
  /// How a task ended: null once its unit of work committed, else its own error or the commit's.
  using Done = std::function<void(std::exception_ptr)>;
  struct UnitHooks {
    std::function<void()> begin;     // opens the unit of work
    std::function<void()> commit;    // commits it (throws on failure)
    std::function<void()> rollback;  // after a failed commit
    std::function<void()> flush;     // after a successful commit: tell the outside
    std::function<void()> discard;   // after a failed one: forget what was to be told
    /// Before each task: returns what undoes what the task will have queued for the outside (it failed).
    std::function<std::function<void()>()> checkpoint;
    /// Before a heavy task's unit begins, every earlier unit committed: publish what reads answer meanwhile.
    std::function<void()> before_heavy;
  };
  using TimerId = std::uint64_t;

  explicit KernelLoop(const core::Clock& clock);
  ~KernelLoop();
  KernelLoop(const KernelLoop&) = delete;
  KernelLoop& operator=(const KernelLoop&) = delete;

  void start(UnitHooks hooks);
  /// Runs what is queued (timers are dropped), then joins. Later posts are refused. Idempotent.
  void stop();
  [[nodiscard]] bool running() const;

  /// Queues a task. Returns false (and calls `done` with an error) once the loop has stopped.
  bool post(Task task, Done done = {});
  /// Queues a long task: it runs in a unit of work of its own, with heavy() true (see the top of this file).
  bool post_heavy(Task task, Done done = {});
  /// A heavy task's unit is running and what reads may answer meanwhile was published (from just before the
  /// unit begins until its callers are told how it ended).
  [[nodiscard]] bool heavy() const { return heavy_.load(std::memory_order_acquire); }
  /// Runs `f` on the loop and waits until its unit of work has committed; returns its result or rethrows.
  /// On the loop's own thread it runs `f` at once (inside the current unit of work).
  template <class F>
  auto call(F&& f) -> std::invoke_result_t<F&> {
    using R = std::invoke_result_t<F&>;
    if (on_loop_thread()) return f();
    auto result = std::make_shared<std::conditional_t<std::is_void_v<R>, char, std::optional<R>>>();
    // the error travels as data and is thrown anew on this thread: the loop's exception object stays on the
    // loop's thread (an exception_ptr shared across threads is refcounted where ThreadSanitizer cannot see)
    std::optional<core::DomainError> error;
    std::promise<void> finished;
    auto future = finished.get_future();
    post(
        [&f, result] {
          if constexpr (std::is_void_v<R>) {
            f();
          } else {
            result->emplace(f());
          }
        },
        [&finished, &error](std::exception_ptr e) {
          if (e) error = as_domain_error(e);
          finished.set_value();
        });
    future.get();
    if (error) throw *error;
    if constexpr (!std::is_void_v<R>) return std::move(**result);
  }
  /// As call(), for a read: while a heavy unit runs (or once one starts while this waits), returns
  /// `fallback()` (an answer from what before_heavy published) instead of waiting for it. `f` is copied
  /// into the task: if the caller is answered by the fallback, the task still runs later, for nobody.
  template <class F, class G>
  auto call_unless_heavy(F f, G fallback) -> std::invoke_result_t<F&> {
    using R = std::invoke_result_t<F&>;
    static_assert(!std::is_void_v<R>, "a read returns what it read");
    if (on_loop_thread()) return f();
    if (heavy()) return fallback();
    // The error is kept as plain strings and thrown anew on this thread: a DomainError's message is a
    // refcounted string inside libstdc++, and this state may be freed on the loop's thread, where
    // ThreadSanitizer could not see that refcount order the free after this thread's last read.
    struct Error {
      core::ErrorKind kind;
      std::string code, message, field;
    };
    struct State {
      bool done = false;
      std::optional<R> result;
      std::optional<Error> error;
    };
    auto st = std::make_shared<State>();
    post(
        [this, st, f = std::move(f)]() mutable {
          auto r = f();
          std::lock_guard lk(reads_mu_);
          st->result.emplace(std::move(r));
        },
        [this, st](std::exception_ptr e) {
          {
            std::optional<Error> error;
            if (e) {
              const auto d = as_domain_error(e);
              error = Error{d.kind(), d.code(), std::string(d.what()), d.field()};
            }
            std::lock_guard lk(reads_mu_);
            st->error = std::move(error);
            st->done = true;
          }
          reads_cv_.notify_all();
        });
    std::unique_lock lk(reads_mu_);
    reads_cv_.wait(lk, [&] { return st->done || heavy(); });
    if (!st->done) {
      lk.unlock();
      return fallback();
    }
    if (st->error) throw core::DomainError(st->error->kind, st->error->code, st->error->message, st->error->field);
    return std::move(*st->result);
  }
  /// What an exception of a task means to its caller: a DomainError as it is, a store failure as unavailable,
  /// a JSON type error as bad input, anything else as internal.
  static core::DomainError as_domain_error(const std::exception_ptr& e);

  /// Runs `task` on the loop once the clock reaches `at` (or at once if it has).
  TimerId at(core::Clock::SteadyTime at, Task task);
  TimerId after(std::chrono::milliseconds d, Task task) { return at(clock_.steady_now() + d, std::move(task)); }
  void cancel(TimerId id);
  /// Looks at the timers again (a fake clock moved).
  void wake();

  [[nodiscard]] bool on_loop_thread() const { return std::this_thread::get_id() == thread_id_.load(); }
  /// Batches run so far (tests wait for the loop to be idle through this).
  [[nodiscard]] std::uint64_t batches() const;
  /// Waits until every task queued before the call has run and its unit committed.
  void drain();

 private:
  struct Item {
    Task task;
    Done done;
    bool heavy = false;
  };
  bool enqueue(Item item);
  void run();
  /// Runs a batch, a heavy item in a unit of its own (before_heavy first).
  void run_items(std::vector<Item>& items);
  void run_batch(std::vector<Item>& items);

  const core::Clock& clock_;
  UnitHooks hooks_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  std::vector<Item> queue_;
  std::multimap<core::Clock::SteadyTime, std::pair<TimerId, Task>> timers_;
  TimerId next_timer_ = 1;
  std::uint64_t wakes_ = 0;
  std::uint64_t batches_ = 0;
  bool started_ = false, stopping_ = false;
  std::thread thread_;
  std::atomic<std::thread::id> thread_id_{};  // written by the loop thread as it starts, read by every caller
  std::atomic<bool> heavy_{false};
  // call_unless_heavy's callers wait here for their answer or for a heavy unit to start
  std::mutex reads_mu_;
  std::condition_variable reads_cv_;
};

}  // namespace fleetd::server
