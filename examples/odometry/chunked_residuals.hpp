// vmpp examples — the residuals of one matching pass, kept in fixed chunks of consecutive points
// so that several threads can match and reduce them without copying residuals between cores, and
// the result is the same for any thread count.
//
// Each chunk is matched into its own buffer, and the thread that matched it forms the chunk's
// part of the normal equations there, while the residuals are still in its cache. The caller then
// adds the chunks' parts in chunk order. The chunks' bounds depend on the point count alone, never
// on the threads, so the sums, and every result built on them, are bitwise the same for one thread
// or many. (Copying the helpers' 192-byte residuals into one vector after them, as
// vmpp::matchAllParallel does, took back what the second thread had gained: `vmpp_lo --threads 2`
// was no faster on `balm_dev` than one thread; README, "LiDAR-only odometry".)
#pragma once

#include <algorithm>
#include <cstddef>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vmpp/residual/point_to_plane.hpp>

#include "odometry/worker_pool.hpp"

namespace vmpp_examples {

class ChunkedResiduals {
 public:
  using Residual = vmpp::PointToPlaneResidual<double>;
  /// Points per chunk: a fixed part of the summation order (changing it changes the last bits of
  /// every alignment). 256 gives the coarse levels of a 7000-point scan (every 4th point) 7 chunks
  /// to share out, the fine level 28, and a 2416-point sweep 10 (512 gave it 5, which two threads
  /// share 3 : 2).
  static constexpr std::size_t kChunkPoints = 256;

  /// Chunks for n points.
  static std::size_t chunksFor(std::size_t n) { return (n + kChunkPoints - 1) / kChunkPoints; }

  /// Matches the points [0, n) of the cloud, chunk by chunk, on `pool` (on the calling thread in
  /// chunk order without one), each chunk's residuals in point order into its own buffer. For every
  /// chunk k, before(k, begin, end) runs first (to prepare that chunk's points: n is given, the
  /// cloud may be written there) and after(k, residuals) once it is matched, on the same thread;
  /// each may write only what belongs to chunk k. Returns the residual count. Buffers keep their
  /// capacity between calls.
  template <typename Cloud, typename Before, typename After>
  std::size_t match(const vmpp::PointToPlaneMatcher<double>& matcher, const Cloud& cloud, std::size_t n,
                    const Eigen::Isometry3d& T_world_body, const vmpp::PointNoiseModeld& noise,
                    const Eigen::Matrix<double, 6, 6>* cov_pose, WorkerPool* pool, Before&& before, After&& after) {
    chunks_ = chunksFor(n);
    if (buffers_.size() < chunks_) buffers_.resize(chunks_);
    const auto job = [&](std::size_t k) {
      const std::size_t begin = k * kChunkPoints, end = std::min(n, begin + kChunkPoints);
      before(k, begin, end);
      matcher.matchRange(cloud, begin, end, T_world_body, noise, buffers_[k], cov_pose);
      after(k, static_cast<const std::vector<Residual>&>(buffers_[k]));
    };
    if (pool) {
      pool->run(chunks_, job);
    } else {
      for (std::size_t k = 0; k < chunks_; ++k) job(k);
    }
    size_ = 0;
    for (std::size_t k = 0; k < chunks_; ++k) size_ += buffers_[k].size();
    return size_;
  }

  /// The same without the per-chunk calls.
  template <typename Cloud>
  std::size_t match(const vmpp::PointToPlaneMatcher<double>& matcher, const Cloud& cloud, std::size_t n,
                    const Eigen::Isometry3d& T_world_body, const vmpp::PointNoiseModeld& noise,
                    const Eigen::Matrix<double, 6, 6>* cov_pose, WorkerPool* pool) {
    return match(matcher, cloud, n, T_world_body, noise, cov_pose, pool, [](std::size_t, std::size_t, std::size_t) {},
                 [](std::size_t, const std::vector<Residual>&) {});
  }

  /// Residuals of the last match().
  std::size_t size() const noexcept { return size_; }
  bool empty() const noexcept { return size_ == 0; }
  /// Chunks of the last match() (some may hold no residual).
  std::size_t chunks() const noexcept { return chunks_; }

  /// f(residual) for every residual of the last match(), in point order.
  template <typename F>
  void forEach(F&& f) const {
    for (std::size_t k = 0; k < chunks_; ++k)
      for (const Residual& r : buffers_[k]) f(r);
  }

  /// The residuals of the last match() in one vector, in point order (for inspection and tests;
  /// the aligners never copy them).
  std::vector<Residual> gather() const {
    std::vector<Residual> out;
    out.reserve(size_);
    forEach([&](const Residual& r) { out.push_back(r); });
    return out;
  }

 private:
  std::vector<std::vector<Residual>> buffers_;
  std::size_t chunks_ = 0, size_ = 0;
};

/// One chunk's part of the normal equations H = Σ wᵢJᵢᵀJᵢ, g = Σ wᵢJᵢᵀhᵢ over N parameters (on
/// cache lines of its own: neighbouring chunks are written by different threads).
template <int N>
struct alignas(64) NormalEquations {
  Eigen::Matrix<double, N, N> H;
  Eigen::Matrix<double, N, 1> g;
};

/// The parts of `chunks` chunks added in chunk order (the order that makes the sum independent of
/// the thread count).
template <int N>
void sumInOrder(const std::vector<NormalEquations<N>>& parts, std::size_t chunks, Eigen::Matrix<double, N, N>& H,
                Eigen::Matrix<double, N, 1>& g) {
  H.setZero();
  g.setZero();
  for (std::size_t k = 0; k < chunks; ++k) {
    H += parts[k].H;
    g += parts[k].g;
  }
}

/// What an alignment works in, kept by the caller between calls so that steady alignments
/// allocate nothing: the residual chunks, each chunk's part of the normal equations, and the
/// worker threads (started on first use for AlignSettings::threads > 1, and again only when that
/// count or the polling time changes).
struct AlignWorkspace {
  ChunkedResiduals residuals;
  std::vector<NormalEquations<6>> rigid_parts;   ///< alignToMap's, one per chunk
  std::vector<NormalEquations<12>> sweep_parts;  ///< alignSweepToMap's

  /// The pool for `threads` whose helpers poll for poll_us before they sleep (WorkerPool), or
  /// none for 1.
  WorkerPool* pool(unsigned threads, unsigned poll_us = WorkerPool::kDefaultSpinMicroseconds) {
    if (threads <= 1) return nullptr;
    if (!pool_ || pool_->threads() != threads || pool_->spinMicroseconds() != poll_us)
      pool_ = std::make_unique<WorkerPool>(threads, poll_us);
    return pool_.get();
  }

 private:
  std::unique_ptr<WorkerPool> pool_;
};

}  // namespace vmpp_examples
