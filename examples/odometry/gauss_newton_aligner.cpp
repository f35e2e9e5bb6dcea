// vmpp examples — alignToMap for the odometry's cloud type (std::vector<Eigen::Vector3d>), compiled
// once into the vmpp_odometry library (gauss_newton_aligner.hpp declares it extern).
#include "odometry/gauss_newton_aligner.hpp"

namespace vmpp_examples {

template AlignResult alignToMap(const vmpp::PointToPlaneMatcher<double>&, const std::vector<Eigen::Vector3d>&,
                                const vmpp::PointNoiseModeld&, const Eigen::Isometry3d&, const AlignSettings&,
                                AlignWorkspace&, const PosePrior*);
template AlignResult alignToMap(const vmpp::PointToPlaneMatcher<double>&, const std::vector<Eigen::Vector3d>&,
                                const vmpp::PointNoiseModeld&, const Eigen::Isometry3d&, const AlignSettings&);

}  // namespace vmpp_examples
