// SPDX-License-Identifier: BSD-3-Clause
// vmpp — point-to-plane residuals against a VoxelMap for any Kalman filter or optimiser
// (VoxelMap++ eq. 12–14, DESIGN §6).
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "vmpp/core/chi_square.hpp"
#include "vmpp/core/plane.hpp"
#include "vmpp/core/point_noise_model.hpp"
#include "vmpp/core/types.hpp"
#include "vmpp/map/point_cloud_traits.hpp"
#include "vmpp/map/voxel_map.hpp"

namespace vmpp {

/// Settings of the residual search and gate.
template <typename Scalar>
struct ResidualSettings {
  /// Two-sided gate in standard deviations: keep h²/σ² < gate_sigma² (3σ: χ²₁ at 99.73%). σ² is the
  /// residual variance plus the pose term when a pose covariance is given. The reference code gates
  /// the signed h, so every outlier behind the plane passes.
  Scalar gate_sigma = Scalar(3);
  /// When the point's own voxel has no plane or fails the gate, also try the face neighbours on the
  /// point's nearer side of each axis, and keep the most likely plane.
  bool search_neighbours = true;
  /// Match against planes of voxels still collecting points (their own fit), not only converged ones.
  bool use_unconverged_planes = true;

  void validate() const {
    if (!std::isfinite(gate_sigma) || !(gate_sigma > Scalar(0)))
      throw std::invalid_argument("vmpp::ResidualSettings::gate_sigma must be finite and > 0");
  }
};

/// One point-to-plane residual and its derivatives.
///
/// Pose convention: T_world_body = (R, t) perturbed as R·Exp(δθ) (right, body frame) and t + δt
/// (world frame), ordered [δθx δθy δθz δtx δty δtz]:
///   h = n̂ᵀ(R p_b + t − c) + δ/‖Ω‖,  ∂h/∂δθ = −n̂ᵀ R [p_b]×,  ∂h/∂δt = n̂ᵀ,  ∂h/∂p_world = n̂ᵀ.
template <typename Scalar>
struct PointToPlaneResidual {
  /// Tag of the constructor that leaves every field unset, for storage that is written in full
  /// before it is read (PointToPlaneMatcher::match): it skips ~24 stores that would be overwritten.
  struct Unset {};

  /// Every value zero, the normal +z, no plane.
  PointToPlaneResidual() noexcept
      : h(0),
        variance(0),
        normal_world(Vec3<Scalar>::UnitZ()),
        p_world(Vec3<Scalar>::Zero()),
        J_pose(Eigen::Matrix<Scalar, 1, 6>::Zero()),
        J_point_world(Eigen::Matrix<Scalar, 1, 3>::Zero()),
        J_plane(Eigen::Matrix<Scalar, 1, 3>::Zero()),
        plane(nullptr),
        father_id(0),
        point_index(0),
        converged_plane(false) {}
  /// Every field unset (indeterminate until written).
  explicit PointToPlaneResidual(Unset) noexcept {}

  Scalar h;                      ///< signed distance of the world point from the plane, m
  /// σ_h² = J_plane Σ_plane J_planeᵀ + n̂ᵀ R Σ_pb Rᵀ n̂ (eq. 14) + σ_e², m², with σ_e² the plane's
  /// excess scatter (Plane::excessScatterVariance; 0 for a plane within its noise)
  Scalar variance;
  Vec3<Scalar> normal_world;     ///< n̂ of the matched plane
  Vec3<Scalar> p_world;
  Eigen::Matrix<Scalar, 1, 6> J_pose;         ///< ∂h/∂[δθ δt]
  Eigen::Matrix<Scalar, 1, 3> J_point_world;  ///< ∂h/∂p_world
  Eigen::Matrix<Scalar, 1, 3> J_plane;        ///< ∂h/∂(a, b, δ)
  /// The matched plane, owned by the map and valid until its next insert: an optimiser can keep
  /// re-evaluating the residual against it (evaluate()) while the correspondence is fixed.
  const Plane<Scalar>* plane;
  std::uint32_t father_id;       ///< root voxel id of the plane (own voxel id for unconverged planes)
  std::uint32_t point_index;     ///< index of the input point (batch form)
  bool converged_plane;          ///< matched a converged voxel's father
};

/// Point-to-plane residuals against a map it references (not owns).
///
/// Thread-safety: all members are const and the map is only read, so any number of threads may
/// compute residuals concurrently while nobody inserts into the map.
template <typename Scalar>
class PointToPlaneMatcher {
 public:
  using Vector3 = Vec3<Scalar>;
  using Matrix3 = Mat3<Scalar>;
  using Matrix6 = Mat6<Scalar>;
  using Pose = Eigen::Transform<Scalar, 3, Eigen::Isometry>;
  using Residual = PointToPlaneResidual<Scalar>;

  /// Throws std::invalid_argument for invalid settings.
  explicit PointToPlaneMatcher(const VoxelMap<Scalar>& map, const ResidualSettings<Scalar>& settings = {})
      : map_(&map), settings_(settings) {
    settings_.validate();
  }

  const ResidualSettings<Scalar>& settings() const noexcept { return settings_; }

  /// Residual of one body point with its body covariance; empty when no plane passes the gate (or
  /// the input is not finite). With cov_pose (6x6, [δθ δt]) the gate also accounts for the pose
  /// uncertainty, J_pose Σ_pose J_poseᵀ, so that an uncertain prediction searches wider; the
  /// reported variance never includes it.
  std::optional<Residual> match(const Vector3& p_body, const Pose& T_world_body, const Matrix3& cov_body,
                                const Matrix6* cov_pose = nullptr) const {
    // Built unset: matchInto writes every field but point_index when it succeeds, and a failure
    // leaves nothing to read.
    std::optional<Residual> r(std::in_place, typename Residual::Unset{});
    if (matchInto(p_body, T_world_body, cov_body, *r, cov_pose)) {
      r->point_index = 0;
    } else {
      r.reset();
    }
    return r;
  }

  /// The same as match(), written into `out` (all fields but point_index); returns false and leaves
  /// `out` unchanged when no plane passes the gate. For callers that keep their own buffers.
  bool matchInto(const Vector3& p_body, const Pose& T_world_body, const Matrix3& cov_body, Residual& out,
                 const Matrix6* cov_pose = nullptr) const {
    const Matrix3 R = T_world_body.linear();
    const Vector3 p_world = R * p_body + T_world_body.translation();
    // No key for a non-finite world point, hence for any non-finite body point or pose.
    const auto key = voxelKeyOf<Scalar>(p_world, map_->settings().voxel_size_m);
    return key && matchPrepared(p_body, p_world, *key, map_->findVoxel(*key), R, cov_body, out, cov_pose);
  }

  /// Batch form: residuals of every point of `cloud_body` with covariances from `noise`, appended to
  /// `out` after clearing it. `out` is reserved to the cloud's size up front, so it allocates at most
  /// once per call and, when the caller keeps the buffer, only for a cloud larger than any before.
  /// point_index says which input point each residual belongs to. Returns out.size().
  /// Faster per point than match() in a loop: it prefetches the map entries of coming points.
  template <typename Cloud>
  std::size_t matchAll(const Cloud& cloud_body, const Pose& T_world_body, const PointNoiseModel<Scalar>& noise,
                       std::vector<Residual>& out, const Matrix6* cov_pose = nullptr) const {
    return matchRange(cloud_body, 0, PointCloudTraits<Cloud>::size(cloud_body), T_world_body, noise, out, cov_pose);
  }

  /// Same for the points [begin, end) of the cloud (used by the parallel helper).
  template <typename Cloud>
  std::size_t matchRange(const Cloud& cloud_body, std::size_t begin, std::size_t end, const Pose& T_world_body,
                         const PointNoiseModel<Scalar>& noise, std::vector<Residual>& out,
                         const Matrix6* cov_pose = nullptr) const {
    using Traits = PointCloudTraits<Cloud>;
    out.clear();
    if (end > begin) out.reserve(end - begin);
    Residual r;
    const Matrix3 R = T_world_body.linear();
    const Vector3 t = T_world_body.translation();
    const Scalar voxel_size = map_->settings().voxel_size_m;
    // A pipeline of loads: kAhead points before a point is matched it is transformed and keyed and
    // its hash slot prefetched; kFind points before, its voxel is found and its record prefetched;
    // kPlane points before, the plane the record points at. Each load then overlaps the work on the
    // points in between (bench_match, BM_MatchAllVmpp: the plane stage took 10 % off in scan order,
    // 20 % in random order; longer distances measured slower). Results are those of matchInto point
    // by point.
    constexpr std::size_t kAhead = 8, kFind = 4, kPlane = 2;  // distances in points
    struct Ahead {
      Vector3 p_body, p_world;
      std::optional<VoxelKey> key;
      std::uint32_t voxel = VoxelMap<Scalar>::kNoVoxel;
    };
    Ahead ring[kAhead];
    const auto prepare = [&](std::size_t j) {
      Ahead& a = ring[j % kAhead];
      a.p_body = Traits::template point<Scalar>(cloud_body, j);
      a.p_world = R * a.p_body + t;
      a.key = voxelKeyOf<Scalar>(a.p_world, voxel_size);  // empty for non-finite points (see matchInto)
      a.voxel = VoxelMap<Scalar>::kNoVoxel;
      if (a.key) map_->prefetch(*a.key);
    };
    const auto find = [&](std::size_t j) {
      Ahead& a = ring[j % kAhead];
      if (!a.key) return;
      a.voxel = map_->findVoxel(*a.key);
      map_->prefetchVoxel(a.voxel);
    };
    for (std::size_t j = begin; j < end && j < begin + kAhead; ++j) prepare(j);
    for (std::size_t j = begin; j < end && j < begin + kFind; ++j) find(j);
    for (std::size_t j = begin; j < end && j < begin + kPlane; ++j) map_->prefetchPlane(ring[j % kAhead].voxel);
    for (std::size_t i = begin; i < end; ++i) {
      const Ahead a = ring[i % kAhead];
      if (i + kAhead < end) prepare(i + kAhead);
      if (i + kFind < end) find(i + kFind);
      if (i + kPlane < end) map_->prefetchPlane(ring[(i + kPlane) % kAhead].voxel);
      if (a.key &&
          matchPrepared(a.p_body, a.p_world, *a.key, a.voxel, R, noise.sensorCovariance(a.p_body), r, cov_pose)) {
        r.point_index = static_cast<std::uint32_t>(i);
        out.push_back(r);
      }
    }
    return out.size();
  }

  /// h, σ_h² and the Jacobians of a body point (body covariance cov_body) against a given plane
  /// (eq. 12–14, σ_h² with the plane's excess scatter), no gate. With a = Rᵀn̂: ∂h/∂δθ = −n̂ᵀR[p_b]× = (p_b × a)ᵀ and n̂ᵀRΣ_bRᵀn̂ = aᵀΣ_b a.
  static Residual evaluate(const Plane<Scalar>& plane, const Vector3& p_body, const Matrix3& R_world_body,
                           const Vector3& p_world, const Matrix3& cov_body) {
    Residual r;
    const Vector3& n = plane.normal();
    r.p_world = p_world;
    r.h = plane.signedDistanceAndVariance(p_world, r.variance, &r.J_plane);
    r.normal_world = n;
    r.J_point_world = n.transpose();
    const Vector3 a = R_world_body.transpose() * n;
    r.variance += quadraticForm(cov_body, a(0), a(1), a(2)) + plane.excessScatterVariance();
    poseJacobian(p_body, a, n, r.J_pose);
    return r;
  }

 private:
  /// One point being matched: what every candidate plane is tested with.
  struct Query {
    const Vector3& p_body;
    const Matrix3& R;  // R_world_body
    Vector3 p_world;
    const Matrix3& cov_body;
    const Matrix6* cov_pose;
    Scalar gate2;
  };
  /// matchInto for a body point whose world point, voxel key and voxel id (findVoxel) are already
  /// computed.
  bool matchPrepared(const Vector3& p_body, const Vector3& p_world, const VoxelKey& key, std::uint32_t voxel,
                     const Matrix3& R_world_body, const Matrix3& cov_body, Residual& out,
                     const Matrix6* cov_pose) const {
    // A non-finite cov_body needs no test of its own: every entry enters aᵀΣ_b a multiplied by
    // products of a (0·∞ is NaN too), so each candidate's variance is non-finite and consider()
    // skips it.
    const Query q{p_body, R_world_body, p_world, cov_body, cov_pose, settings_.gate_sigma * settings_.gate_sigma};
    Best best;
    consider(q, voxel, best, out);
    if (!best.found && settings_.search_neighbours) considerNeighbours(q, key, best, out);
    return best.found;
  }

  /// The best candidate so far (its residual is in the caller's `out`).
  struct Best {
    bool found = false;
    Scalar z2 = Scalar(0);
    Scalar gate_var = Scalar(0);
  };

  /// Tests the plane of voxel id v (or none for kNoVoxel); writes the residual into out when it
  /// passes the gate and is more likely than the best so far.
  void consider(const Query& q, std::uint32_t v, Best& best, Residual& out) const {
    const auto m = map_->lookupVoxel(v);
    if (!m || (!m->converged && !settings_.use_unconverged_planes)) return;
    // Value and variance first, in locals; the residual is written only for a candidate the gate
    // keeps and that beats the best so far.
    const Plane<Scalar>& plane = *m->plane;
    Eigen::Matrix<Scalar, 1, 3> J_plane;
    Scalar variance;
    const Scalar h = plane.signedDistanceAndVariance(q.p_world, variance, &J_plane);
    const Vector3 a = q.R.transpose() * plane.normal();
    variance += quadraticForm(q.cov_body, a(0), a(1), a(2)) + plane.excessScatterVariance();
    // A plane whose covariance has lost its meaning cannot give a likelihood: skip it.
    if (!(variance > Scalar(0)) || !std::isfinite(variance)) return;
    Scalar gate_var = variance;
    Eigen::Matrix<Scalar, 1, 6> J_pose;
    if (q.cov_pose) {
      poseJacobian(q.p_body, a, plane.normal(), J_pose);
      gate_var += poseVariance(J_pose, *q.cov_pose);
    }
    const Scalar z2 = h * h / gate_var;
    if (!(z2 < q.gate2)) return;  // two-sided: |h| beyond the gate on either side
    // Most likely plane: highest Gaussian density of h, i.e. smallest z² + log σ².
    if (best.found && !(z2 + std::log(gate_var / best.gate_var) < best.z2)) return;
    if (!q.cov_pose) poseJacobian(q.p_body, a, plane.normal(), J_pose);
    out.h = h;
    out.variance = variance;
    out.normal_world = plane.normal();
    out.p_world = q.p_world;
    out.J_pose = J_pose;
    out.J_point_world = plane.normal().transpose();
    out.J_plane = J_plane;
    out.plane = m->plane;
    out.father_id = m->father_id;
    out.converged_plane = m->converged;
    best.found = true;
    best.z2 = z2;
    best.gate_var = gate_var;
  }

  /// J Σ_pose Jᵀ for the 1x6 pose Jacobian, in scalars like quadraticForm (Σ_pose need not be
  /// symmetric: every entry is used).
  static Scalar poseVariance(const Eigen::Matrix<Scalar, 1, 6>& J, const Matrix6& cov_pose) {
    Scalar sum = Scalar(0);
    for (int j = 0; j < 6; ++j) {
      Scalar col = Scalar(0);
      for (int i = 0; i < 6; ++i) col += J(i) * cov_pose(i, j);
      sum += col * J(j);
    }
    return sum;
  }

  /// ∂h/∂[δθ δt] = [(p_b × a)ᵀ, n̂ᵀ] with a = Rᵀn̂, element by element (Eigen's packet path for a
  /// 1x3 float block trips GCC 12's -Warray-bounds, and scalar stores forward to later loads).
  static void poseJacobian(const Vector3& p, const Vector3& a, const Vector3& n, Eigen::Matrix<Scalar, 1, 6>& J) {
    J(0) = p(1) * a(2) - p(2) * a(1);
    J(1) = p(2) * a(0) - p(0) * a(2);
    J(2) = p(0) * a(1) - p(1) * a(0);
    J(3) = n(0);
    J(4) = n(1);
    J(5) = n(2);
  }

  /// The face neighbours on the point's nearer side of each axis.
  void considerNeighbours(const Query& q, const VoxelKey& k, Best& best, Residual& out) const {
    const Vector3 centre = k.template centre<Scalar>(map_->settings().voxel_size_m);
    const auto step = [&](int axis) -> std::int32_t { return q.p_world(axis) >= centre(axis) ? 1 : -1; };
    const auto inRange = [](std::int32_t c, std::int32_t s) {
      return std::abs(static_cast<std::int64_t>(c) + s) <= kMaxVoxelKeyComponent;
    };
    const std::int32_t sx = step(0), sy = step(1), sz = step(2);
    // The three chains of loads (slot, record, plane) are independent: start each stage for all
    // three before the next, then consider them in axis order (ties keep the first).
    VoxelKey keys[3];
    int n = 0;
    if (inRange(k.x, sx)) keys[n++] = k.offset(sx, 0, 0);
    if (inRange(k.y, sy)) keys[n++] = k.offset(0, sy, 0);
    if (inRange(k.z, sz)) keys[n++] = k.offset(0, 0, sz);
    for (int i = 0; i < n; ++i) map_->prefetch(keys[i]);
    std::uint32_t ids[3];
    for (int i = 0; i < n; ++i) {
      ids[i] = map_->findVoxel(keys[i]);
      map_->prefetchVoxel(ids[i]);
    }
    for (int i = 0; i < n; ++i) map_->prefetchPlane(ids[i]);
    for (int i = 0; i < n; ++i) consider(q, ids[i], best, out);
  }

  const VoxelMap<Scalar>* map_;
  ResidualSettings<Scalar> settings_;
};

}  // namespace vmpp
