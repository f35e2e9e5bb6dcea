// Real data: 237 s of a real 100 Hz IMU with a 10 Hz reference trajectory of the IMU body
// (imu_trajectory). The rotation the IESKF's propagation integrates from the gyro over 1 s windows
// must match the reference rotation change to < 1° (issue 5). The gyro bias is not known; it is
// taken as zero, as the check does.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "odometry/ieskf.hpp"

namespace {
struct Stamped {
  double t;
  Eigen::Quaterniond q;
};
}  // namespace

TEST_CASE("imu_trajectory: gyro integration over 1 s windows matches the reference to < 1 deg", "[realdata][imu]") {
  const std::string dir = std::getenv("VMPP_DATASET_DIR");
  std::vector<vmpp_examples::ImuMeasurement> imu;
  {
    std::ifstream f(dir + "/imu.txt");
    REQUIRE(f);
    vmpp_examples::ImuMeasurement m;
    while (f >> m.t >> m.acc.x() >> m.acc.y() >> m.acc.z() >> m.gyro.x() >> m.gyro.y() >> m.gyro.z()) imu.push_back(m);
  }
  std::vector<Stamped> traj;
  {
    std::ifstream f(dir + "/traj.txt");
    REQUIRE(f);
    double t, x, y, z, qx, qy, qz, qw;
    while (f >> t >> x >> y >> z >> qx >> qy >> qz >> qw) traj.push_back({t, Eigen::Quaterniond(qw, qx, qy, qz).normalized()});
  }
  REQUIRE(imu.size() > 20000);
  REQUIRE(traj.size() > 2000);

  std::vector<double> errors_deg;
  for (std::size_t w = 0; w + 10 < traj.size(); w += 10) {
    const double t0 = traj[w].t, t1 = traj[w + 10].t;
    if (t0 < imu.front().t || t1 > imu.back().t) continue;
    vmpp_examples::NavState x;  // identity, zero bias
    double t = t0;
    std::size_t k = static_cast<std::size_t>(
        std::upper_bound(imu.begin(), imu.end(), t0, [](double v, const auto& m) { return v < m.t; }) - imu.begin());
    k = k == 0 ? 0 : k - 1;  // imu[k].t <= t0 < imu[k + 1].t
    while (t < t1 && k + 1 < imu.size()) {
      const double t_next = std::min(t1, imu[k + 1].t);
      const Eigen::Vector3d gyro = 0.5 * (imu[k].gyro + imu[k + 1].gyro);
      x = vmpp_examples::propagateNominal(x, gyro, Eigen::Vector3d::Zero(), t_next - t);
      t = t_next;
      if (t >= imu[k + 1].t) ++k;
    }
    const Eigen::Matrix3d R_ref = (traj[w].q.conjugate() * traj[w + 10].q).toRotationMatrix();
    errors_deg.push_back(Eigen::AngleAxisd(R_ref.transpose() * x.R).angle() * 180.0 / 3.14159265358979323846);
  }
  REQUIRE(errors_deg.size() > 200);
  std::vector<double> sorted = errors_deg;
  std::sort(sorted.begin(), sorted.end());
  WARN(errors_deg.size() << " windows of 1 s: rotation error median " << sorted[sorted.size() / 2] << " deg, max "
                         << sorted.back() << " deg");
  CHECK(sorted.back() < 1.0);
}
