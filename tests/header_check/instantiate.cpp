// Explicit instantiation of every class template of the library for float and double, compiled with
// -Wall -Wextra -Wpedantic -Wconversion -Wshadow (and -Werror with VMPP_HEADER_CHECK): parsing a
// header alone does not compile a template's members, this does. It is also the one file of the
// build's own programs (examples, benchmarks, example tests; target vmpp_explicit_instances) that
// compiles VoxelMap<float> and VoxelMap<double>: see vmpp/explicit_instantiation.hpp.
#include <vmpp/explicit_instantiation.hpp>
#include <vmpp/residual/point_to_plane_parallel.hpp>

namespace vmpp {
template struct PointNoiseSettings<float>;
template struct PointNoiseSettings<double>;
template class PointNoiseModel<float>;
template class PointNoiseModel<double>;
template class Plane<float>;
template class Plane<double>;
template struct PlaneFitSettings<float>;
template struct PlaneFitSettings<double>;
template class PlaneAccumulator<float>;
template class PlaneAccumulator<double>;
template Mat3<float> fitJacobianWrtPoint(const PlaneFit<float>&, const Vec3<float>&);
template Mat3<double> fitJacobianWrtPoint(const PlaneFit<double>&, const Vec3<double>&);
template std::optional<VoxelKey> voxelKeyOf(const Vec3<float>&, float);
template std::optional<VoxelKey> voxelKeyOf(const Vec3<double>&, double);
template Vec3<float> VoxelKey::centre(float) const;
template Vec3<double> VoxelKey::centre(double) const;
template struct VoxelMapSettings<float>;
template struct VoxelMapSettings<double>;
template struct ResidualSettings<float>;
template struct ResidualSettings<double>;
template class PointToPlaneMatcher<float>;
template class PointToPlaneMatcher<double>;
template Mat3<float> so3Exp(const Vec3<float>&);
template Mat3<double> so3Exp(const Vec3<double>&);
template Mat3<float> so3RightJacobian(const Vec3<float>&);
template Mat3<double> so3RightJacobian(const Vec3<double>&);
}  // namespace vmpp
