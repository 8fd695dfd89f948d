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
// A long task (putting a round's or a re-plan's plan in effect: its rows and its graph are made on the pool
// first, and the unit still takes 5-20 ms at 1,000 robots) is posted with post_heavy: it runs in a unit of
// its own, after the tasks before it have committed, so that it neither delays their commit nor takes them
// down with it if it fails. Reads wait for it like for any unit: publishing a copy of the state for them
// beforehand cost more than the unit (docs/architecture.md, "Long units").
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
  /// Queues a long task: it runs in a unit of work of its own (see the top of this file).
  bool post_heavy(Task task, Done done = {});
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
        [&finished, &error](const std::exception_ptr& e) {
          if (e) error = as_domain_error(e);
          finished.set_value();
        });
    future.get();
    if (error) throw *error;
    if constexpr (!std::is_void_v<R>) return std::move(**result);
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
  /// Runs a batch, a heavy item in a unit of its own.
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
};

}  // namespace fleetd::server
