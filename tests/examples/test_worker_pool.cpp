// The aligners' threads (examples/odometry/worker_pool.hpp) and chunked residuals
// (chunked_residuals.hpp): every job runs once whatever the thread count, exceptions come back to
// the caller and leave the pool usable, chunked matching gives matchAll's residuals in matchAll's
// order, and an alignment's and vmpp_lio's result is bitwise the same on 1, 2 and 3 threads.
#include <catch2/catch.hpp>

#include <atomic>
#include <cmath>
#include <cstddef>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <vmpp/vmpp.hpp>

#include "odometry/chunked_residuals.hpp"
#include "odometry/gauss_newton_aligner.hpp"
#include "odometry/lidar_inertial_odometry.hpp"
#include "odometry/lidar_odometry.hpp"
#include "odometry/worker_pool.hpp"
#include "sim/simulator.hpp"

namespace worker_pool_test {

/// A room's floor and two walls (6 m, 3 m high), 2 cm noise, in a map of 0.5 m voxels, and a scan of it seen from
/// `T_world_body`: n points, some of them off every surface (no plane to match).
struct Room {
  vmpp::VoxelMapd map;
  vmpp::PointNoiseModeld noise;
  std::vector<Eigen::Vector3d> scan;

  Room(std::size_t n, const Eigen::Isometry3d& T_world_body, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 6.0);
    std::normal_distribution<double> e(0.0, 0.02);
    const auto surfacePoint = [&](int face) {
      const double a = u(rng), b = u(rng) * 0.5;
      // Each surface in the middle of a voxel layer (0.25 m), not on a face between two.
      if (face == 0) return Eigen::Vector3d(a, b * 2.0, 0.25 + e(rng));
      if (face == 1) return Eigen::Vector3d(0.25 + e(rng), a, b);
      return Eigen::Vector3d(a, 0.25 + e(rng), b);
    };
    std::vector<Eigen::Vector3d> world;
    for (int k = 0; k < 6000; ++k) world.push_back(surfacePoint(k % 3));
    map.insert(world, Eigen::Isometry3d::Identity(), noise, Eigen::Matrix<double, 6, 6>::Zero());
    for (std::size_t k = 0; k < n; ++k) {
      const Eigen::Vector3d p = k % 7 == 6 ? Eigen::Vector3d(u(rng), u(rng), 1.5 + u(rng)) : surfacePoint(int(k % 3));
      scan.push_back(T_world_body.inverse() * p);
    }
  }
};

}  // namespace worker_pool_test

TEST_CASE("WorkerPool: every job once for any thread and job count", "[worker_pool]") {
  CHECK_THROWS_WITH(vmpp_examples::WorkerPool(0), Catch::Contains("threads"));
  for (const unsigned threads : {1u, 2u, 3u, 5u}) {
    for (const unsigned spin_us : {0u, 100u}) {
      vmpp_examples::WorkerPool pool(threads, spin_us);
      CHECK(pool.threads() == threads);
      // Runs of every size, back to back, as the aligners call it; the counts keep each run's
      // jobs apart from the last run's.
      std::vector<std::atomic<int>> hits(64);
      for (int round = 0; round < 300; ++round) {
        const std::size_t count = std::size_t(round % 65);
        for (auto& h : hits) h.store(0);
        pool.run(count, [&](std::size_t k) { hits[k].fetch_add(1); });
        int wrong = 0;
        for (std::size_t k = 0; k < hits.size(); ++k) wrong += hits[k].load() != (k < count ? 1 : 0);
        INFO(threads << " threads, spin " << spin_us << " us, round " << round << ", " << count << " jobs");
        REQUIRE(wrong == 0);
      }
    }
  }
}

TEST_CASE("WorkerPool: a job's exception reaches the caller and the pool stays usable", "[worker_pool]") {
  for (const unsigned threads : {1u, 2u, 4u}) {
    vmpp_examples::WorkerPool pool(threads);
    std::atomic<int> ran{0};
    const auto job = [&](std::size_t k) {
      ran.fetch_add(1);
      if (k == 3) throw std::runtime_error("job 3 failed");
    };
    CHECK_THROWS_WITH(pool.run(20, job), "job 3 failed");
    CHECK(ran.load() >= 4);   // job 3 and the three before it at least
    CHECK(ran.load() <= 20);  // none twice
    std::atomic<int> after{0};
    pool.run(10, [&](std::size_t) { after.fetch_add(1); });
    CHECK(after.load() == 10);
  }
}

TEST_CASE("ChunkedResiduals: matchAll's residuals in matchAll's order on any thread count", "[worker_pool][residual]") {
  const Eigen::Isometry3d T = Eigen::Translation3d(0.3, -0.2, 0.1) * Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ());
  // Sizes below one chunk, at a chunk's bound, and across several with a partial last one.
  const std::size_t chunk = vmpp_examples::ChunkedResiduals::kChunkPoints;
  for (const std::size_t n : {std::size_t(0), std::size_t(5), chunk, chunk + 1, 7 * chunk + 13}) {
    const worker_pool_test::Room room(n, T, 3);
    const vmpp::PointToPlaneMatcher<double> matcher(room.map);
    std::vector<vmpp::PointToPlaneResidual<double>> serial;
    Eigen::Matrix<double, 6, 6> cov_pose = Eigen::Matrix<double, 6, 6>::Identity() * 1e-4;
    matcher.matchAll(room.scan, T, room.noise, serial, &cov_pose);
    if (n > 100) REQUIRE(serial.size() > n / 2);  // the scan mostly matches
    for (const unsigned threads : {1u, 2u, 3u}) {
      vmpp_examples::AlignWorkspace ws;
      // A workspace used before on a larger cloud keeps no stale chunk.
      const worker_pool_test::Room big(9 * chunk, T, 4);
      const vmpp::PointToPlaneMatcher<double> big_matcher(big.map);
      ws.residuals.match(big_matcher, big.scan, big.scan.size(), T, big.noise, nullptr, ws.pool(threads));
      std::vector<std::size_t> seen_chunks;
      std::atomic<std::size_t> before_points{0}, outside_chunk{0};
      std::vector<int> after_calls(vmpp_examples::ChunkedResiduals::chunksFor(n), 0);
      const std::size_t count = ws.residuals.match(
          matcher, room.scan, n, T, room.noise, &cov_pose, ws.pool(threads),
          [&](std::size_t, std::size_t begin, std::size_t end) { before_points.fetch_add(end - begin); },
          [&](std::size_t k, const std::vector<vmpp::PointToPlaneResidual<double>>& r) {
            // On the workers: no Catch assertion here (it is not thread-safe), counts instead.
            after_calls[k] += 1;  // each k from one thread only
            for (const auto& x : r) outside_chunk += x.point_index < k * chunk || x.point_index >= (k + 1) * chunk;
          });
      INFO(n << " points, " << threads << " threads");
      CHECK(before_points.load() == n);
      CHECK(outside_chunk.load() == 0);
      for (const int c : after_calls) CHECK(c == 1);
      CHECK(count == serial.size());
      CHECK(ws.residuals.size() == serial.size());
      CHECK(ws.residuals.chunks() == vmpp_examples::ChunkedResiduals::chunksFor(n));
      const auto gathered = ws.residuals.gather();
      REQUIRE(gathered.size() == serial.size());
      std::size_t differ = 0;
      for (std::size_t i = 0; i < serial.size(); ++i)
        differ += gathered[i].point_index != serial[i].point_index || gathered[i].h != serial[i].h ||
                  gathered[i].variance != serial[i].variance || gathered[i].J_pose != serial[i].J_pose ||
                  gathered[i].plane != serial[i].plane;
      CHECK(differ == 0);
    }
  }
}

TEST_CASE("alignToMap: bitwise the same result on 1, 2 and 3 threads, and the pool kept", "[worker_pool][align]") {
  const Eigen::Isometry3d T_true = Eigen::Translation3d(0.3, -0.2, 0.1) * Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ());
  const worker_pool_test::Room room(9 * vmpp_examples::ChunkedResiduals::kChunkPoints + 100, T_true, 5);
  const vmpp::PointToPlaneMatcher<double> matcher(room.map);
  const Eigen::Isometry3d T_start =
      T_true * Eigen::Translation3d(0.04, -0.03, 0.02) * Eigen::AngleAxisd(0.02, Eigen::Vector3d(1, 2, 3).normalized());
  vmpp_examples::AlignSettings s;
  vmpp_examples::AlignWorkspace ws;
  const vmpp_examples::AlignResult one = vmpp_examples::alignToMap(matcher, room.scan, room.noise, T_start, s, ws);
  // The alignment does real work: from 5.4 cm and 1.1° off it converges to within a quarter of
  // that. (Not closer: the room's noise, 2 cm along each surface's normal, is not the noise model's,
  // whose bearing term is smaller at grazing incidence, so the result ends 4–9 mm off, beyond its
  // covariance. With the model's own noise a room like it gave a pose NEES of 7.9 for 6 until the
  // planes' excess scatter was counted; test_shared_plane_covariance.cpp now checks such a room.)
  REQUIRE(one.converged);
  CHECK((one.T_world_body.translation() - T_true.translation()).norm() <
        0.25 * (T_start.translation() - T_true.translation()).norm());
  for (const unsigned threads : {2u, 3u}) {
    s.threads = threads;
    for (int repeat = 0; repeat < 2; ++repeat) {
      const vmpp_examples::AlignResult r = vmpp_examples::alignToMap(matcher, room.scan, room.noise, T_start, s, ws);
      vmpp_examples::WorkerPool* pool = ws.pool(threads);
      INFO(threads << " threads, call " << repeat);
      CHECK(r.T_world_body.matrix() == one.T_world_body.matrix());
      CHECK(r.covariance == one.covariance);
      CHECK(r.iterations == one.iterations);
      CHECK(r.residuals == one.residuals);
      REQUIRE(pool != nullptr);
      CHECK(pool->threads() == threads);
      CHECK(ws.pool(threads) == pool);  // the same pool while the count stays
    }
  }
  CHECK(ws.pool(1) == nullptr);
  // Helpers that sleep at once between passes give the same result, from a new pool.
  s.threads = 2;
  s.thread_poll_us = 0;
  const vmpp_examples::AlignResult asleep = vmpp_examples::alignToMap(matcher, room.scan, room.noise, T_start, s, ws);
  CHECK(asleep.T_world_body.matrix() == one.T_world_body.matrix());
  CHECK(asleep.covariance == one.covariance);
  REQUIRE(ws.pool(2, 0) != nullptr);
  CHECK(ws.pool(2, 0)->spinMicroseconds() == 0);
}

TEST_CASE("LidarInertialOdometry: two threads give the states of one", "[worker_pool][lio][sim]") {
  vmpp_examples::LioSettings bad;
  bad.threads = 0;
  CHECK_THROWS_WITH(vmpp_examples::LidarInertialOdometry(bad), Catch::Contains("threads"));
  bad.threads = 65;
  CHECK_THROWS_WITH(vmpp_examples::LidarInertialOdometry(bad), Catch::Contains("threads"));
  bad.threads = 2;
  bad.thread_poll_us = 100001;
  CHECK_THROWS_WITH(vmpp_examples::LidarInertialOdometry(bad), Catch::Contains("thread_poll_us"));
  vmpp_examples::LidarOdometrySettings bad_lo;
  bad_lo.thread_poll_us = 100001;
  CHECK_THROWS_WITH(vmpp_examples::LidarOdometry(bad_lo), Catch::Contains("thread_poll_us"));
  // The simulated street with its noise: the static second, then the start of the drive.
  vmpp_sim::SimSettings ss;
  ss.scene = "street";
  ss.seed = 2;
  vmpp_sim::Simulator sim(ss);
  const auto imu = sim.imu();
  vmpp_examples::LioSettings one;
  one.T_body_lidar = ss.T_body_lidar;
  vmpp_examples::LioSettings two = one;
  two.threads = 2;
  vmpp_examples::LidarInertialOdometry a(one), b(two);
  std::size_t next = 0, compared = 0;
  for (std::size_t i = 0; i < 30; ++i) {
    const auto scan = sim.scan(i);
    for (; next < imu.size() && imu[next].t <= scan.t_end + 1e-9; ++next) {
      a.addImu({imu[next].t, imu[next].gyro_radps, imu[next].acc_mps2});
      b.addImu({imu[next].t, imu[next].gyro_radps, imu[next].acc_mps2});
    }
    const auto ra = a.processScan(scan.points_lidar, scan.dt_s, scan.t_start, scan.t_end);
    const auto rb = b.processScan(scan.points_lidar, scan.dt_s, scan.t_start, scan.t_end);
    INFO("scan " << i);
    CHECK(ra.initialised == rb.initialised);
    if (!ra.initialised) continue;
    ++compared;
    CHECK(ra.T_world_body.matrix() == rb.T_world_body.matrix());
    CHECK(ra.cov_pose == rb.cov_pose);
    CHECK(ra.residuals == rb.residuals);
    CHECK(ra.iterations == rb.iterations);
  }
  CHECK(compared >= 15);
}
