// WorkerPool (examples/odometry/worker_pool.hpp) under ThreadSanitizer: runs of every size back to
// back as the aligners call it (polling helpers, and helpers that fell asleep), jobs that write
// their own slot read by the caller after run(), exceptions, and pools destroyed idle and right
// after a run. Built and run by tests/cmake/tsan_check.cmake; exits non-zero on a wrong result,
// and the check fails on any ThreadSanitizer report.
#include <chrono>
#include <cstdio>
#include <stdexcept>
#include <thread>
#include <vector>

#include "odometry/worker_pool.hpp"

namespace {

int failures = 0;

void expect(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "worker_pool_stress: %s\n", what);
    ++failures;
  }
}

void stress(unsigned threads, unsigned spin_us, int rounds) {
  vmpp_examples::WorkerPool pool(threads, spin_us);
  std::vector<double> part(40, 0.0);  // as the aligners' per-chunk parts: written by a worker, read by the caller
  for (int round = 0; round < rounds; ++round) {
    const std::size_t count = std::size_t(round % 41);
    pool.run(count, [&](std::size_t k) { part[k] = double(k) * 0.5 + round; });
    double sum = 0;
    for (std::size_t k = 0; k < count; ++k) sum += part[k];
    const double expected = 0.25 * double(count) * double(count - (count > 0 ? 1 : 0)) + double(round) * double(count);
    expect(sum == expected, "a run's parts do not add up");
    // Now and then a pause longer than the polling, so that the helpers sleep and are woken.
    if (round % 97 == 0) std::this_thread::sleep_for(std::chrono::microseconds(2 * spin_us + 50));
  }
  bool thrown = false;
  try {
    pool.run(16, [&](std::size_t k) {
      part[k] = 1.0;
      if (k == 5) throw std::runtime_error("job 5");
    });
  } catch (const std::runtime_error&) {
    thrown = true;
  }
  expect(thrown, "a job's exception did not reach the caller");
  int after = 0;
  std::vector<int> hit(8, 0);
  pool.run(8, [&](std::size_t k) { hit[k] = 1; });
  for (int h : hit) after += h;
  expect(after == 8, "the pool did not run every job after an exception");
}

}  // namespace

int main() {
  for (const unsigned threads : {2u, 3u, 4u})
    for (const unsigned spin_us : {0u, 20u, 100u}) stress(threads, spin_us, 2000);
  {
    vmpp_examples::WorkerPool idle(3);  // destroyed without a run
  }
  std::printf("worker_pool_stress: %s\n", failures ? "FAILED" : "ok");
  return failures ? 1 : 0;
}
