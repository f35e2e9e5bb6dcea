// Downstream smoke program: fit a plane through the installed/embedded headers.
#include <cstdio>
#include <string>

#include <vmpp/vmpp.hpp>

int main() {
  vmpp::PlaneAccumulatorf acc;
  for (int i = 0; i < 25; ++i)
    acc.add(Eigen::Vector3f(0.1f * float(i % 5), 0.1f * float(i / 5), 2.0f), 1e-4f * Eigen::Matrix3f::Identity());
  const auto fit = acc.fit();
  if (!fit || fit->plane.mainAxis() != vmpp::Axis::Z || std::string(vmpp::kVersionString).empty()) {
    std::fprintf(stderr, "consumer: unexpected fit\n");
    return 1;
  }
  std::printf("vmpp %s consumer: normal z = %.3f\n", vmpp::kVersionString, double(fit->plane.normal().z()));
  return 0;
}
