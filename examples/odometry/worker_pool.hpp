// vmpp examples — a fixed set of worker threads kept between calls, for the aligners' matching
// passes. An alignment matches its points 5–40 times per scan, a few hundred microseconds each:
// starting threads for every pass costs about 45 µs a pass on the 2-core VM of the README's
// figures, and waking sleeping ones through a condition variable about 20 µs. So a helper that has
// finished a pass first waits for the next one by polling (a pause instruction at a time) for a
// short while, `spin_us`, before it goes to sleep: passes that follow each other within it start at
// once, and an idle pool sleeps.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace vmpp_examples {

/// `threads` − 1 helper threads that wait between calls of run(); the calling thread is the last
/// worker. One caller at a time (a pool per caller), and run() must not be called from inside a
/// job.
class WorkerPool {
 public:
  /// The polling time the odometries' settings start from, and the most they accept (0.1 s), µs.
  static constexpr unsigned kDefaultSpinMicroseconds = 100, kMaxSpinMicroseconds = 100000;

  /// Helpers poll for the next run() for spin_us microseconds before they sleep (0: sleep at once).
  /// Throws std::invalid_argument for 0 threads.
  explicit WorkerPool(unsigned threads, unsigned spin_us = kDefaultSpinMicroseconds)
      : threads_(threads), spin_(spin_us) {
    if (threads == 0) throw std::invalid_argument("WorkerPool: threads must be at least 1");
    helpers_.reserve(threads - 1);
    for (unsigned t = 1; t < threads; ++t) helpers_.emplace_back([this] { work(); });
  }

  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  ~WorkerPool() {
    {
      std::lock_guard<std::mutex> lock(m_);
      stop_.store(true, std::memory_order_release);
    }
    wake_.notify_all();
    for (auto& t : helpers_) t.join();
  }

  unsigned threads() const noexcept { return threads_; }
  unsigned spinMicroseconds() const noexcept { return spin_; }

  /// Calls job(k) once for every k in [0, count), spread over the threads as each becomes free,
  /// and returns when all calls have returned. Which thread runs which k is not fixed: a job
  /// that writes only what belongs to its k gives the same result for any thread count. The first
  /// exception a job throws is rethrown here, after the others have finished (the jobs not yet
  /// started are skipped).
  /// The job is called through a plain pointer to it (no std::function, which would allocate for
  /// the aligners' closures on every pass).
  template <typename Job>
  void run(std::size_t count, Job&& job) {
    if (count == 0) return;
    if (helpers_.empty() || count == 1) {
      for (std::size_t k = 0; k < count; ++k) job(k);
      return;
    }
    using J = std::remove_reference_t<Job>;
    job_ = const_cast<void*>(static_cast<const void*>(std::addressof(job)));
    call_ = [](void* j, std::size_t k) { (*static_cast<J*>(j))(k); };
    count_ = count;
    error_ = nullptr;
    next_.store(0, std::memory_order_relaxed);
    busy_.store(static_cast<unsigned>(helpers_.size()), std::memory_order_relaxed);
    {
      std::lock_guard<std::mutex> lock(m_);  // a sleeping helper tests the generation under it
      generation_.fetch_add(1, std::memory_order_release);
    }
    wake_.notify_all();
    take();
    // The helpers' last jobs: poll, then sleep.
    if (!pollUntil([this] { return busy_.load(std::memory_order_acquire) == 0; })) {
      std::unique_lock<std::mutex> lock(m_);
      done_.wait(lock, [this] { return busy_.load(std::memory_order_acquire) == 0; });
    }
    job_ = nullptr;
    if (error_) std::rethrow_exception(std::exchange(error_, nullptr));
  }

 private:
  static void pause() noexcept {
#if defined(__x86_64__) || defined(__i386__)
    _mm_pause();
#elif defined(__aarch64__) || defined(__arm__)
    asm volatile("yield");
#endif
  }

  /// Polls `ready` for spin_us; whether it became true.
  template <typename Ready>
  bool pollUntil(Ready&& ready) const {
    if (ready()) return true;
    if (spin_ == 0) return false;
    const auto until = std::chrono::steady_clock::now() + std::chrono::microseconds(spin_);
    for (;;) {
      for (int i = 0; i < 64; ++i) {
        pause();
        if (ready()) return true;
      }
      if (std::chrono::steady_clock::now() > until) return false;
    }
  }

  /// Runs the current run()'s jobs until none is left; an exception stops the handing out and is
  /// kept.
  void take() {
    void* const job = job_;
    void (*const call)(void*, std::size_t) = call_;
    const std::size_t count = count_;
    for (;;) {
      const std::size_t k = next_.fetch_add(1, std::memory_order_relaxed);
      if (k >= count) return;
      try {
        call(job, k);
      } catch (...) {
        std::lock_guard<std::mutex> lock(m_);
        if (!error_) error_ = std::current_exception();
        next_.store(count, std::memory_order_relaxed);
      }
    }
  }

  void work() {
    std::uint64_t seen = 0;
    for (;;) {
      const auto started = [&] {
        return stop_.load(std::memory_order_acquire) || generation_.load(std::memory_order_acquire) != seen;
      };
      if (!pollUntil(started)) {
        std::unique_lock<std::mutex> lock(m_);
        wake_.wait(lock, started);
      }
      if (stop_.load(std::memory_order_acquire)) return;
      seen = generation_.load(std::memory_order_acquire);
      take();
      if (busy_.fetch_sub(1, std::memory_order_acq_rel) == 1) {
        std::lock_guard<std::mutex> lock(m_);  // the caller tests busy_ under it before it sleeps
        done_.notify_one();
      }
    }
  }

  unsigned threads_;
  unsigned spin_;
  std::vector<std::thread> helpers_;
  std::mutex m_;
  std::condition_variable wake_, done_;
  // Written by run() before the generation is raised (release), read by the helpers after they see
  // it (acquire).
  void* job_ = nullptr;
  void (*call_)(void*, std::size_t) = nullptr;
  std::size_t count_ = 0;
  std::exception_ptr error_;
  std::atomic<std::size_t> next_{0};
  std::atomic<unsigned> busy_{0};
  std::atomic<std::uint64_t> generation_{0};
  std::atomic<bool> stop_{false};
};

}  // namespace vmpp_examples
