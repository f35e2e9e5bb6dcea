// SPDX-License-Identifier: BSD-3-Clause
// vmpp — the mergeable voxel plane map of VoxelMap++ (paper §III-C, Algorithm 1, eq. 9–11;
// DESIGN §4–5).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <istream>
#include <iterator>
#include <ostream>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include "vmpp/core/chi_square.hpp"
#include "vmpp/core/plane.hpp"
#include "vmpp/core/plane_accumulator.hpp"
#include "vmpp/core/point_noise_model.hpp"
#include "vmpp/core/types.hpp"
#include "vmpp/map/binary_io.hpp"
#include "vmpp/map/plane_forest.hpp"
#include "vmpp/map/voxel_hash_table.hpp"
#include "vmpp/map/point_cloud_traits.hpp"
#include "vmpp/map/voxel_key.hpp"

namespace vmpp {

/// How two coplanar fathers are fused into one (DESIGN §5).
enum class FusionMode : std::uint8_t {
  /// Sum the two trees' moment accumulators and refit: the least-squares plane over every point
  /// ever merged, with its eq. 8 covariance.
  kExact = 0,
  /// Information form at a common anchor and main axis: Σ = (Σ₁⁻¹ + Σ₂⁻¹)⁻¹, n = Σ(Σ₁⁻¹n₁ + Σ₂⁻¹n₂).
  kInformation = 1,
  /// The paper's trace weighting (eq. 10–11): n = (tr Σ₂·n₁ + tr Σ₁·n₂)/(tr Σ₁ + tr Σ₂),
  /// Σ = w₁²Σ₁ + w₂²Σ₂ with the same weights.
  kTrace = 2,
};

/// Settings of VoxelMap. Every field has a unit and a source; validate() throws naming the field.
template <typename Scalar>
struct VoxelMapSettings {
  /// Edge of a voxel, metres. 0.5 m as in VoxelMap++'s evaluation.
  Scalar voxel_size_m = Scalar(0.5);
  /// Points a voxel collects before its first fit (the reference code fits above 5).
  std::uint32_t points_to_first_fit = 5;
  /// Points at which a voxel converges: its plane is frozen and offered to merging (paper: 50; the
  /// reference code uses 100).
  std::uint32_t points_to_converge = 50;
  /// Fit settings, including the planarity threshold on λ_min (m²).
  PlaneFitSettings<Scalar> fit{};
  /// Merge converged coplanar voxels into fathers (Algorithm 1). Off: every voxel keeps its plane.
  bool merging = true;
  /// How fathers are fused; the default is the mode the floor test measures best.
  FusionMode fusion = FusionMode::kExact;
  /// Neighbours a newly converged voxel is tested against: 6 (faces), 18 (+edges) or 26 (+corners).
  int merge_neighbourhood = 26;
  /// Confidence of the coplanarity test on γ = Δᵀ(Σ₁+Σ₂)⁻¹Δ (eq. 9): merge when γ is below the χ²₃
  /// quantile of this probability. The paper uses 0.95 (γ < 7.815); a voxel is tested essentially once
  /// (when it converges), so 0.95 leaves ~5% of the voxels of a flat floor as separate fathers
  /// (measured: 82 of 1600). 0.999 (γ < 16.27) leaves ~0.1% while a 5 cm step between 0.5 m voxels
  /// still gives γ ≈ 300.
  double coplanarity_confidence = 0.999;
  /// A plane takes part in the eq. 9 test only when its in-plane extent is well above its
  /// thickness: λ_mid ≥ ratio·λ_min of its points. Below that (a plane clipping a voxel corner) its
  /// (a, b, δ) covariance is not trustworthy — on a 45° roof such voxels have mean NEES 4.8 — so it
  /// joins a reliable neighbouring father only if its points fit that father's plane (a point
  /// residual χ²_N test from the moments), and is never compared through its own parameters.
  /// Measured on the roof: ratio 10 brings the reliable voxels' NEES to 3.2. 0: every plane is reliable.
  Scalar reliable_extent_ratio = Scalar(10);
  /// Physical guard against over-confident covariances: largest angle between the two normals, rad.
  /// Default 10° (0.1745 rad): well outside the normal noise of a converged 0.5 m voxel (σ ≈ 1.1° at
  /// 2 cm point noise), so that the χ² test decides; 3° rejected a third of the true coplanar pairs
  /// in the floor test.
  Scalar max_normal_angle_rad = Scalar(0.1745);
  /// Physical guard: largest distance of each plane's anchor from the other plane, metres. Default
  /// 2 cm, below the 5 cm steps a map must keep apart.
  Scalar max_offset_m = Scalar(0.02);
  /// Memory bound: at most this many voxels (0: unbounded). The map reserves its tables for this many
  /// at construction (a loaded map at its first insert, so that loading a file allocates in
  /// proportion to the file), so they never grow, and before creating a voxel beyond the bound it
  /// evicts the least recently hit eviction_fraction of its voxels (VoxelMap::evictLeastRecentlyHit).
  /// The bytes it can hold are then at most VoxelMap::memoryBoundBytes(). A program that loads maps
  /// it did not write should set its own bound (VoxelMapLoadOptions::max_voxels), or check the loaded
  /// settings().max_voxels before inserting.
  std::size_t max_voxels = 0;
  /// Share of max_voxels evicted at once when the bound is reached (amortises the compaction).
  double eviction_fraction = 0.1;
  /// Change detection (0: off). A point landing in a converged voxel is compared with the voxel's
  /// father plane: beyond change_gate_sigma (point and plane uncertainty, the plane's excess scatter
  /// included) it moves the voxel's score
  /// one step towards its side of the plane, within the gate one step back towards 0. When the score
  /// reaches ±change_hits — persistently contradicted, from one side — the voxel leaves its father
  /// and collects afresh, so it can converge to the surface that is there now. The father keeps its
  /// plane for its remaining kids (kids hold no moments of their own, so it cannot be refitted
  /// without the detached voxel).
  /// With change detection on, a voxel that reaches points_to_converge without a planar fit does not
  /// give up either (the paper freezes it as non-planar): it drops its points and collects afresh.
  /// A voxel that was still collecting when its surface changed holds points of both surfaces (a
  /// wall, then a panel 0.2 m in front of it) and fails the planarity test; frozen, it would never
  /// map the new surface. Measured on the simulator's `dynamic` scene (README): the mean end drift
  /// of ten seeds falls from 2.2x to 0.8x the static corridor's. Where nothing changes, a voxel that
  /// is not planar keeps collecting and refitting, and matches its own fit whenever that passes; it
  /// also keeps its plane record (benchmarks/bench_voxel_map.cpp: 1.4x the bytes and 1.09x the time
  /// for a floor-and-walls map built from scratch). memoryBoundBytes() already counts a record for
  /// every voxel.
  std::uint32_t change_hits = 0;
  Scalar change_gate_sigma = Scalar(4);
  /// Face margin, in standard deviations of the point along each axis (0: off). A point closer
  /// than this to a face of its voxel is also added to the neighbour across that face, if that
  /// neighbour exists, is still collecting, and the surface there (its plane, or the point's own
  /// voxel's while it has none) is within 30° of parallel to the face. Without it, a surface lying
  /// near a voxel face is seen by each of the two voxels through a one-sided cut of its noise, and
  /// each plane is biased towards its own voxel's inside by up to σ·√(2/π) ≈ 0.8σ (1.6 cm at 2 cm
  /// noise; measured on simulated walls that lie on voxel faces). With 3σ each voxel sees that
  /// surface's noise whole. The margin never creates a voxel and its points take no part in change
  /// detection. A shared point can reach two kids of one father, so an exact-fusion father counts
  /// it twice, and which points are shared depends on their noise: for a surface near a face,
  /// merged into one father from both sides, the copies pull the father towards the face.
  /// Measured on a 2 m x 2 m level patch of 4000 points at 2 cm, merged (mean NEES of the matched
  /// plane's distance at points of the patch, 1 is the mean, 300 trials; `ctest -R "near a voxel
  /// face"`): 2.05, 2.14, 18.2 and 4.19 with the surface 0, 1, 2 and 3σ above the face (without
  /// the margin 190, 28 and 1.8 at 0–2σ), and 3.6 for a patch crossing a face at 17° (3.7
  /// without). face_margin_shares brings these into the χ² band, at a cost on some scenes.
  Scalar face_margin_sigma = Scalar(3);
  /// Face margin with shares (with merging; off by default). Two changes to the margin: a point it
  /// shares goes to its voxel and the receivers with equal weights summing to 1
  /// (PlaneAccumulator::add), so that a father holding several of them counts it once, where whole
  /// copies count it in every voxel; and the distance to a face is that of the point's projection
  /// onto the plane its voxel keys by (as assign_by_projection; the father's for a converged
  /// voxel, the routing fit while collecting), so that every point of a surface near a face is
  /// shared, not those whose noise took them near it. The level patch 0 / 1 / 2 / 3σ above a face
  /// (see face_margin_sigma): mean NEES 1.07 / 0.93 / 0.97 / 1.12 (band 0.84–1.16), against 2.05 /
  /// 2.14 / 18.2 / 4.19; the patch crossing faces at 17°, 0.91 against 3.70; the largest father
  /// of a 10 m floor tilted 17° (χ²₃, 3 expected), 4.23 against 6.05 over 10 floors (3.42 against
  /// 6.17 over 30, scratch). Its cost: a voxel whose shared points are only part of its points (the
  /// first ones, taken before it had a neighbour or a plane to share by, or beyond the margin)
  /// weights them less than the rest and is pulled towards its inside, so that two voxels of a
  /// surface on a face can stay apart: on vmpp_lo's spinning street, whose façades lie on voxel
  /// faces, 16 % more fathers and 3× the ATE (0.012–0.019 → 0.037–0.051 m over three seeds;
  /// README).
  bool face_margin_shares = false;
  /// Key points by their projection onto the local plane. A point's voxel is decided by its noisy
  /// coordinates, and near a face that a surface crosses at an angle the noise along the face
  /// normal is largely noise along the surface normal: each voxel keeps the points whose noise
  /// pushed them inside, which biases its plane, and a father fused from such kids keeps the bias
  /// while its covariance shrinks with every kid. With this on, a point that lands in a voxel with
  /// a plane is keyed by its most likely point on that plane, p − Σ_p n̂ (h / n̂ᵀΣ_p n̂) (h its signed
  /// distance), whose position does not depend on the noise along n̂. Only points within 3σ of the
  /// plane are moved (the others are not of this surface), and only where the plane is known better
  /// than the point (a fit of points on a line is not); a collecting voxel keys by the fit it had at
  /// 1, 2, 4, … times points_to_first_fit points, so that the map does not depend on how the points
  /// are split into inserts. The voxel accumulates the point's own coordinates.
  /// Measured on a 2 m x 2 m patch of 4000 points at 2 cm, merged (mean NEES of the matched plane's
  /// distance at points of the patch, 1 is the mean): crossing faces at 45°, 1.48 → 1.07; at 17°
  /// without the face margin 3.72 → 1.85, but with it (the default) 3.62 → 3.70, because the
  /// margin's copies, which fathers count twice, dominate there (with face_margin_shares 0.99 →
  /// 0.91; see face_margin_sigma). On
  /// vmpp_lo's runs (README) it leaves balm_dev and the spinning scenes as they were (the street
  /// 7 % better) and helps the rosette ones most: the corridor's mean ATE over 8 seeds 0.96 → 0.51 m.
  /// Its price: a sliver voxel (a plane clipping a voxel edge) whose points no longer fit its
  /// father stays apart more often (on a 45° roof, in 7 of 8 seeds against 1), and a collecting
  /// voxel's routing fit, a plane record (160 bytes in double) until it converges.
  bool assign_by_projection = true;

  void validate() const {
    auto fail = [](const char* field, const std::string& why) {
      throw std::invalid_argument(std::string("vmpp::VoxelMapSettings::") + field + " " + why);
    };
    if (!std::isfinite(voxel_size_m) || !(voxel_size_m > Scalar(0))) fail("voxel_size_m", "must be finite and > 0");
    if (points_to_first_fit < 3) fail("points_to_first_fit", "must be >= 3");
    if (points_to_converge < points_to_first_fit) fail("points_to_converge", "must be >= points_to_first_fit");
    if (merge_neighbourhood != 6 && merge_neighbourhood != 18 && merge_neighbourhood != 26)
      fail("merge_neighbourhood", "must be 6, 18 or 26");
    if (!(coplanarity_confidence > 0.0 && coplanarity_confidence < 1.0))
      fail("coplanarity_confidence", "must be in (0, 1)");
    if (!std::isfinite(max_normal_angle_rad) || !(max_normal_angle_rad > Scalar(0)))
      fail("max_normal_angle_rad", "must be > 0");
    if (!std::isfinite(max_offset_m) || !(max_offset_m > Scalar(0))) fail("max_offset_m", "must be > 0");
    if (!std::isfinite(reliable_extent_ratio) || reliable_extent_ratio < Scalar(0))
      fail("reliable_extent_ratio", "must be finite and >= 0");
    if (fusion != FusionMode::kExact && fusion != FusionMode::kInformation && fusion != FusionMode::kTrace)
      fail("fusion", "is not a FusionMode");
    if (max_voxels > (std::size_t{1} << 31)) fail("max_voxels", "must be at most 2^31");
    if (max_voxels != 0 && max_voxels < 16) fail("max_voxels", "must be 0 (unbounded) or at least 16");
    if (!(eviction_fraction > 0.0 && eviction_fraction <= 0.5)) fail("eviction_fraction", "must be in (0, 0.5]");
    if (change_hits > 30000) fail("change_hits", "must be at most 30000");
    if (!std::isfinite(change_gate_sigma) || !(change_gate_sigma > Scalar(0)))
      fail("change_gate_sigma", "must be finite and > 0");
    if (!std::isfinite(face_margin_sigma) || face_margin_sigma < Scalar(0))
      fail("face_margin_sigma", "must be finite and >= 0");
    fit.validate();
  }
};

/// What VoxelMap::load may set differently from the file.
struct VoxelMapLoadOptions {
  /// The loaded map's memory bound (VoxelMapSettings::max_voxels) in place of the file's, for a
  /// program that must keep a map it did not write within its own budget; 0 keeps the file's bound
  /// (which may be 0, unbounded). A file holding more voxels than this is refused. Like the setting,
  /// 0 or 16 to 2³¹ (std::invalid_argument otherwise).
  std::size_t max_voxels = 0;
};

/// What one insert did.
struct InsertResult {
  std::size_t accepted = 0;          ///< points added to a voxel (or dropped into a converged one)
  std::size_t rejected_invalid = 0;  ///< non-finite point or invalid covariance
  std::size_t rejected_range = 0;    ///< beyond the voxel key range
  std::size_t newly_converged = 0;   ///< voxels that converged during this insert
  std::size_t merges = 0;            ///< unions performed by Algorithm 1
  /// Coplanarity tests that said no, by reason (a pair can be tested again from another neighbour).
  std::size_t merge_rejected_angle = 0;   ///< normals further apart than max_normal_angle_rad
  std::size_t merge_rejected_offset = 0;  ///< offset beyond max_offset_m
  std::size_t merge_rejected_chi2 = 0;    ///< γ beyond the coplanarity quantile (eq. 9), or not comparable
  std::size_t merge_rejected_residual = 0;  ///< a low-extent plane whose points do not fit the father
  std::size_t merge_skipped_unreliable = 0;  ///< both planes of low extent: not compared
  std::size_t evicted_voxels = 0;  ///< voxels evicted to stay within VoxelMapSettings::max_voxels
  std::size_t reopened = 0;        ///< converged voxels re-opened by change detection
  /// Voxels that reached points_to_converge without a plane and, change detection being on,
  /// started collecting afresh instead of freezing as non-planar.
  std::size_t restarted_nonplanar = 0;
  std::size_t margin_shared = 0;   ///< extra additions to neighbours within the face margin
  std::size_t routed = 0;  ///< points keyed by their projection to another voxel (assign_by_projection)
};

/// Counts of the map, and the bytes its containers hold.
struct VoxelMapStats {
  std::size_t voxels = 0;         ///< voxels in the table
  std::size_t collecting = 0;     ///< voxels still collecting points (not converged, not given up)
  std::size_t planar_voxels = 0;  ///< voxels that have a plane (own or their father's)
  std::size_t converged = 0;      ///< converged planar voxels (members of the forest's trees)
  std::size_t fathers = 0;        ///< roots among converged planar voxels (singletons included)
  std::size_t kids = 0;           ///< converged planar voxels that are not roots
  std::size_t points_held = 0;    ///< points summarised in live accumulators (no point is stored)
  std::size_t plane_records = 0;  ///< voxels holding a plane + covariance + moments record: collecting
                                  ///< voxels and fathers; kids and non-planar voxels hold none
  /// Bytes requested from the allocator by the hash table, the voxel, forest and work vectors
  /// (capacities) and the plane records; allocator overhead not included.
  std::size_t bytes_held = 0;
};

/// What an eviction did.
struct EvictionResult {
  std::size_t evicted_voxels = 0;
  std::size_t fathers_removed = 0;   ///< trees of which no voxel survived
  std::size_t fathers_rehomed = 0;   ///< trees whose root voxel went but kids stayed: the father plane
                                     ///< moved to a surviving kid, which became the root
};

/// A plane found for a query point.
template <typename Scalar>
struct PlaneMatch {
  const Plane<Scalar>* plane = nullptr;  ///< owned by the map; valid until the next insert
  std::uint32_t father_id = 0;           ///< root voxel id, stable while the map is not changed
  bool converged = false;                ///< from a converged (frozen) voxel or father
};

/// The mergeable voxel plane map.
///
/// Thread-safety: const members (queries, stats) may run concurrently with each other; insert must
/// not run concurrently with anything. Plane pointers returned by queries stay valid until the next
/// insert or clear.
template <typename Scalar>
class VoxelMap {
 public:
  using Vector3 = Vec3<Scalar>;
  using Matrix3 = Mat3<Scalar>;
  using Settings = VoxelMapSettings<Scalar>;

  /// Throws std::invalid_argument naming the first invalid field.
  explicit VoxelMap(const Settings& settings = Settings()) : VoxelMap(settings, DeferReservation{}) {
    reserveBound();
  }
  VoxelMap(VoxelMap&&) noexcept = default;
  VoxelMap& operator=(VoxelMap&&) noexcept = default;
  VoxelMap(const VoxelMap&) = delete;
  VoxelMap& operator=(const VoxelMap&) = delete;

  const Settings& settings() const noexcept { return settings_; }

  /// Inserts world points with their world covariances (m²). Sizes must match (std::invalid_argument
  /// otherwise). Points are accepted or counted as rejected; the map stays consistent either way.
  InsertResult insert(const std::vector<Vector3>& p_world, const std::vector<Matrix3>& cov_world) {
    return insert<std::vector<Vector3>, Scalar>(p_world, cov_world);
  }

  /// Same for any point container with a PointCloudTraits specialisation (float or double points
  /// and covariances).
  template <typename Cloud, typename CovScalar>
  InsertResult insert(const Cloud& points_world, const std::vector<Mat3<CovScalar>>& cov_world) {
    using Traits = PointCloudTraits<Cloud>;
    const std::size_t n = Traits::size(points_world);
    if (n != cov_world.size())
      throw std::invalid_argument("vmpp::VoxelMap::insert: " + std::to_string(n) + " points but " +
                                  std::to_string(cov_world.size()) + " covariances");
    reserveBound();
    InsertResult res;
    newly_converged_.clear();
    ++stamp_;
    for (std::size_t i = 0; i < n; ++i)
      insertOne(Traits::template point<Scalar>(points_world, i), cov_world[i].template cast<Scalar>(), res);
    finishInsert(res);
    return res;
  }

  /// Inserts body-frame points: p_world = T_world_body·p_body, with world covariances from the
  /// noise model and the pose covariance (PointNoiseModel::worldCovariance: right rotation
  /// perturbation, [δθ δt] order).
  template <typename Cloud>
  InsertResult insert(const Cloud& points_body, const Eigen::Transform<Scalar, 3, Eigen::Isometry>& T_world_body,
                      const PointNoiseModel<Scalar>& noise, const Mat6<Scalar>& cov_pose = Mat6<Scalar>::Zero()) {
    using Traits = PointCloudTraits<Cloud>;
    const std::size_t n = Traits::size(points_body);
    const Matrix3 R = T_world_body.linear();
    const Vector3 t = T_world_body.translation();
    reserveBound();
    InsertResult res;
    newly_converged_.clear();
    ++stamp_;
    for (std::size_t i = 0; i < n; ++i) {
      const Vector3 p_body = Traits::template point<Scalar>(points_body, i);
      insertOne(Vector3(R * p_body + t), noise.worldCovariance(R, p_body, cov_pose), res);
    }
    finishInsert(res);
    return res;
  }

  /// Plane for a world point: its voxel's father plane (converged) or its own current plane.
  std::optional<PlaneMatch<Scalar>> lookup(const Vector3& p_world) const {
    const auto key = voxelKeyOf<Scalar>(p_world, settings_.voxel_size_m);
    if (!key) return std::nullopt;
    return lookup(*key);
  }

  std::optional<PlaneMatch<Scalar>> lookup(const VoxelKey& key) const { return lookupVoxel(findVoxel(key)); }

  /// Id of the voxel at key, or kNoVoxel. Ids are those of PlaneMatch::father_id: stable while the
  /// map is not changed. With lookupVoxel and the prefetch hints below, a batch query finds each
  /// voxel once and overlaps the loads of coming points with the work on the current one.
  static constexpr std::uint32_t kNoVoxel = VoxelHashTable::kEmpty;
  std::uint32_t findVoxel(const VoxelKey& key) const noexcept { return table_.find(key); }

  /// lookup() of a voxel id from findVoxel; kNoVoxel, or any id the map does not hold, gives no plane.
  std::optional<PlaneMatch<Scalar>> lookupVoxel(std::uint32_t v) const {
    if (v >= voxels_.size()) return std::nullopt;  // also kNoVoxel
    const MatchRecord m = matchRecord(v);
    if (!m.payload) return std::nullopt;
    return PlaneMatch<Scalar>{&m.payload->plane, m.id, m.converged};
  }

  /// Hints, no effect on results. prefetch(key): starts loading the key's hash slot, some points
  /// before findVoxel(key). prefetchVoxel(v): its record, before prefetchPlane(v): the plane
  /// lookupVoxel(v) will read (it follows the record, which should be loaded by then).
  void prefetch(const VoxelKey& key) const noexcept { table_.prefetch(key); }
  void prefetchVoxel(std::uint32_t v) const noexcept {
    if (v >= voxels_.size()) return;
    detail::prefetchRead(&voxels_[v]);
  }
  void prefetchPlane(std::uint32_t v) const noexcept {
    if (v >= voxels_.size()) return;
    const Payload* pl = matchRecord(v).payload;
    if (!pl) return;
    const char* b = reinterpret_cast<const char*>(&pl->plane);
    for (const char* end = b + sizeof(Plane<Scalar>); b < end; b += 64) detail::prefetchRead(b);
  }

  /// Father id (root voxel id) of the voxel holding p_world, if it is converged and planar.
  std::optional<std::uint32_t> fatherOf(const Vector3& p_world) const {
    const auto m = lookup(p_world);
    if (!m || !m->converged) return std::nullopt;
    return m->father_id;
  }

  VoxelMapStats stats() const {
    VoxelMapStats s;
    s.voxels = voxels_.size();
    std::size_t payload_bytes = 0;
    for (std::uint32_t v = 0; v < voxels_.size(); ++v) {
      const Voxel& vx = voxels_[v];
      const Payload* pl = payloads_[v].get();
      if (pl) {
        payload_bytes += sizeof(Payload) + (pl->route ? sizeof(Plane<Scalar>) : 0);
        ++s.plane_records;
        s.points_held += static_cast<std::size_t>(pl->acc.size());
      }
      if (vx.state == State::kConverged) {
        ++s.converged;
        ++s.planar_voxels;
        if (forest_.isRoot(v)) ++s.fathers; else ++s.kids;
      } else if (vx.state == State::kCollecting) {
        ++s.collecting;
        if (pl && pl->has_plane) ++s.planar_voxels;
      }
    }
    s.bytes_held = table_.bytesHeld() + voxels_.capacity() * sizeof(Voxel) +
                   payloads_.capacity() * sizeof(std::unique_ptr<Payload>) + forest_.bytesHeld() + payload_bytes +
                   (newly_converged_.capacity() + stale_.capacity()) * sizeof(std::uint32_t);
    return s;
  }

  /// Calls f(father_id, plane, kid_count) for every father (root of converged planar voxels).
  template <typename F>
  void forEachFather(F&& f) const {
    for (std::uint32_t v = 0; v < voxels_.size(); ++v)
      if (voxels_[v].state == State::kConverged && forest_.isRoot(v))
        f(v, static_cast<const Plane<Scalar>&>(payloads_[v]->plane), forest_.kidCount(v));
  }

  /// Calls f(voxel_id, key, father_id) for every converged planar voxel.
  template <typename F>
  void forEachConvergedVoxel(F&& f) const {
    for (std::uint32_t v = 0; v < voxels_.size(); ++v)
      if (voxels_[v].state == State::kConverged) f(v, voxels_[v].key, forest_.root(v));
  }

  const PlaneForest& forest() const noexcept { return forest_; }

  /// With VoxelMapSettings::max_voxels set: the most bytes stats().bytes_held can report (the tables
  /// reserved for the bound plus one plane record per voxel); 0 when the map is unbounded.
  std::size_t memoryBoundBytes() const noexcept {
    const std::size_t n = settings_.max_voxels;
    if (n == 0) return 0;
    const std::size_t per_voxel =
        sizeof(Voxel) + sizeof(std::unique_ptr<Payload>) + sizeof(Payload) + 2 * sizeof(std::uint32_t) +
        (settings_.assign_by_projection ? sizeof(Plane<Scalar>) : 0);
    return VoxelHashTable::bytesToReserve(n) + n * per_voxel + PlaneForest::bytesToReserve(n);
  }

  /// Evicts every voxel whose centre is farther than radius_m from centre_world (e.g. the sensor).
  /// A father lives while any of its voxels does (see EvictionResult). Voxel and father ids change;
  /// plane pointers from earlier queries are invalidated.
  EvictionResult evictOutside(const Vector3& centre_world, Scalar radius_m) {
    if (!centre_world.allFinite() || !std::isfinite(radius_m) || radius_m < Scalar(0))
      throw std::invalid_argument("vmpp::VoxelMap::evictOutside: centre and radius must be finite, radius >= 0");
    const Scalar r2 = radius_m * radius_m, size = settings_.voxel_size_m;
    return compact([&](const Voxel& vx) {
      return (vx.key.template centre<Scalar>(size) - centre_world).squaredNorm() <= r2;
    });
  }

  /// Evicts every voxel for which evict(key) is true (same rules as evictOutside).
  template <typename Pred>
  EvictionResult evictIf(Pred&& evict) {
    return compact([&](const Voxel& vx) { return !evict(static_cast<const VoxelKey&>(vx.key)); });
  }

  /// Evicts the `count` voxels that were hit (received a point) longest ago; ties by voxel age.
  EvictionResult evictLeastRecentlyHit(std::size_t count) {
    if (count == 0 || voxels_.empty()) return {};
    if (count >= voxels_.size()) {
      EvictionResult r;
      r.evicted_voxels = voxels_.size();
      forEachFather([&](std::uint32_t, const Plane<Scalar>&, std::uint32_t) { ++r.fathers_removed; });
      clearKeepingCapacity();
      return r;
    }
    // The count-th smallest stamp: evict stamps below it, and at it the oldest voxels first.
    std::vector<std::uint32_t> stamps(voxels_.size());
    for (std::size_t v = 0; v < voxels_.size(); ++v) stamps[v] = voxels_[v].last_hit;
    std::nth_element(stamps.begin(), stamps.begin() + static_cast<std::ptrdiff_t>(count - 1), stamps.end());
    const std::uint32_t cut = stamps[count - 1];
    std::size_t below = 0;
    for (const Voxel& vx : voxels_) below += vx.last_hit < cut ? 1 : 0;
    std::size_t at_cut_to_evict = count - below;
    std::vector<char> evict(voxels_.size(), 0);
    for (std::size_t v = 0; v < voxels_.size(); ++v) {
      if (voxels_[v].last_hit < cut) evict[v] = 1;
      else if (voxels_[v].last_hit == cut && at_cut_to_evict > 0) {
        evict[v] = 1;
        --at_cut_to_evict;
      }
    }
    std::size_t i = 0;
    return compact([&](const Voxel&) { return !evict[i++]; });
  }

  /// Checks every structural invariant (O(voxels)): the table maps each voxel's key to its id; the
  /// forest has one node per voxel with depth ≤ 2 and consistent kid counts; converged voxels point
  /// to a converged root that holds the father's plane record, kids and non-planar voxels hold none,
  /// collecting voxels hold theirs; every held plane is finite. Returns an empty string when they all
  /// hold, otherwise the first violation.
  std::string checkInvariants() const {
    if (forest_.size() != voxels_.size()) return "forest has " + std::to_string(forest_.size()) + " nodes for " +
                                                  std::to_string(voxels_.size()) + " voxels";
    if (table_.size() != voxels_.size()) return "table has " + std::to_string(table_.size()) + " keys for " +
                                                 std::to_string(voxels_.size()) + " voxels";
    if (payloads_.size() != voxels_.size()) return "payload slots for " + std::to_string(payloads_.size()) + " of " +
                                                    std::to_string(voxels_.size()) + " voxels";
    std::vector<std::uint32_t> kids(voxels_.size(), 0);
    for (std::uint32_t v = 0; v < voxels_.size(); ++v) {
      const Voxel& vx = voxels_[v];
      const Payload* pl = payloads_[v].get();
      // The message is built only for a violation (this runs after every fuzzer operation).
      const auto id = [v](const char* what) { return "voxel " + std::to_string(v) + ": " + what; };
      if (table_.find(vx.key) != v) return id("the table does not map its key to it");
      const std::uint32_t r = forest_.root(v);
      if (r >= voxels_.size()) return id("root out of range");
      if (forest_.root(r) != r) return id("depth > 2 (its root is not a root)");
      if (r != v) ++kids[r];
      switch (vx.state) {
        case State::kCollecting:
          if (r != v) return id("collecting but in a tree");
          if (!pl) return id("collecting without a plane record");
          if (pl->stale) return id("collecting with a stale fit");
          // Its plane state is the fit of its moments (addedPoint defers fits only within an insert).
          if (pl->acc.size() >= settings_.points_to_first_fit) {
            const auto fit = pl->acc.fit(settings_.fit);
            const bool planar = fit && fit->planar;
            if (pl->has_plane != planar) return id("plane state is not the fit of its points");
            if (planar && (pl->plane.params() != fit->plane.params() || pl->plane.covariance() != fit->plane.covariance() ||
                           pl->plane.excessScatterVariance() != fit->plane.excessScatterVariance()))
              return id("plane is not the fit of its points");
          } else if (pl->has_plane) {
            return id("a plane from fewer points than points_to_first_fit");
          }
          break;
        case State::kNonPlanar:
          if (r != v) return id("non-planar but in a tree");
          if (pl) return id("non-planar with a plane record");
          break;
        case State::kConverged:
          if (voxels_[r].state != State::kConverged) return id("converged with a root that is not");
          if (r == v && !pl) return id("father without a plane record");
          if (r != v && pl) return id("kid holding a plane record");
          if (r == v && !pl->has_plane) return id("father without a plane");
          break;
        default:
          return id("invalid state");
      }
      if (pl && (!pl->plane.params().allFinite() || !pl->plane.covariance().allFinite()))
        return id("plane not finite");
      if (pl && !(pl->plane.excessScatterVariance() >= Scalar(0) && std::isfinite(pl->plane.excessScatterVariance())))
        return id("excess scatter not finite and >= 0");
      // The cached match record against the rule it caches, evaluated on the current tree and records.
      const MatchRecord rule = matchRule(v);
      if (vx.match_id != rule.id || vx.match != rule.payload) return id("stale cached match record");
    }
    for (std::uint32_t v = 0; v < voxels_.size(); ++v)
      if (forest_.isRoot(v) && forest_.kidCount(v) != kids[v])
        return "voxel " + std::to_string(v) + ": kid count " + std::to_string(forest_.kidCount(v)) + ", members " +
               std::to_string(kids[v]);
    return {};
  }

  /// The version of the binary format save() writes and load() reads (no other is read).
  static constexpr std::uint32_t fileVersion() noexcept { return kFileVersion; }

  /// Writes the whole map — settings, voxels, forest, planes, covariances, moments — in vmpp's
  /// binary format (version fileVersion()): "VMPPMAP\0", u32 version, u32 sizeof(Scalar), u32
  /// byte-order mark, the payload, and a 64-bit FNV-1a checksum of everything after the magic. Throws
  /// std::runtime_error when the stream fails.
  void save(std::ostream& out) const {
    detail::ByteWriter w;
    w.put(kFileVersion);
    w.put(static_cast<std::uint32_t>(sizeof(Scalar)));
    w.put(kByteOrderMark);
    const Settings& st = settings_;
    w.put(st.voxel_size_m);
    w.put(st.points_to_first_fit);
    w.put(st.points_to_converge);
    w.put(static_cast<std::uint64_t>(st.fit.min_points));
    w.put(st.fit.planarity_max_min_eigenvalue_m2);
    w.put(st.fit.planarity_min_mid_to_min_ratio);
    w.put(st.fit.degenerate_eigenvalue_ratio);
    w.put(static_cast<std::uint8_t>(st.fit.compensate_noise_bias));
    w.put(st.fit.max_slope_variance);
    w.put(static_cast<std::uint8_t>(st.fit.count_excess_scatter));
    w.put(st.fit.excess_scatter_sigma);
    w.put(static_cast<std::uint8_t>(st.merging));
    w.put(static_cast<std::uint8_t>(st.fusion));
    w.put(static_cast<std::int32_t>(st.merge_neighbourhood));
    w.put(st.coplanarity_confidence);
    w.put(st.reliable_extent_ratio);
    w.put(st.max_normal_angle_rad);
    w.put(st.max_offset_m);
    w.put(static_cast<std::uint64_t>(st.max_voxels));
    w.put(st.eviction_fraction);
    w.put(st.change_hits);
    w.put(st.change_gate_sigma);
    w.put(st.face_margin_sigma);
    w.put(static_cast<std::uint8_t>(st.assign_by_projection));
    w.put(static_cast<std::uint8_t>(st.face_margin_shares));
    w.put(stamp_);
    w.put(static_cast<std::uint64_t>(voxels_.size()));
    for (std::uint32_t v = 0; v < voxels_.size(); ++v) {
      const Voxel& vx = voxels_[v];
      w.put(vx.key.x);
      w.put(vx.key.y);
      w.put(vx.key.z);
      w.put(vx.last_hit);
      w.put(static_cast<std::uint8_t>(vx.state));
      w.put(vx.change_score);
      w.put(forest_.root(v));
      w.put(static_cast<std::uint8_t>(payloads_[v] ? 1 : 0));
      if (!payloads_[v]) continue;
      const Payload& pl = *payloads_[v];
      w.put(static_cast<std::uint8_t>(pl.has_plane));
      w.put(static_cast<std::uint8_t>(pl.reliable));
      w.put(static_cast<std::uint8_t>(pl.plane.mainAxis()));
      w.put(static_cast<std::uint8_t>(pl.route ? 1 : 0));
      if (pl.route) {
        w.put(static_cast<std::uint8_t>(pl.route->mainAxis()));
        putMatrix(w, pl.route->anchor());
        putMatrix(w, pl.route->params());
        putMatrix(w, pl.route->covariance());
        w.put(pl.route->excessScatterVariance());
      }
      putMatrix(w, pl.plane.anchor());
      putMatrix(w, pl.plane.params());
      putMatrix(w, pl.plane.covariance());
      w.put(pl.plane.excessScatterVariance());
      putAccumulator(w, pl.acc);
    }
    const std::uint64_t sum = detail::fnv1a64(w.bytes().data(), w.bytes().size());
    w.put(sum);
    out.write(kMagic, sizeof kMagic);
    out.write(w.bytes().data(), static_cast<std::streamsize>(w.bytes().size()));
    if (!out) throw std::runtime_error("vmpp::VoxelMap::save: the stream failed");
  }

  /// Reads a map written by save(). Throws std::runtime_error naming the problem — not a vmpp map,
  /// unsupported version, other scalar type or byte order, truncated, checksum mismatch, invalid
  /// settings or content — and never returns a partially loaded map. A loaded map answers queries
  /// exactly as the saved one did; matching against it without inserting is localisation. Its
  /// memory is in proportion to the file: a bounded map reserves the tables for its max_voxels at
  /// its first insert (VoxelMapSettings::max_voxels).
  static VoxelMap load(std::istream& in) { return load(in, VoxelMapLoadOptions{}); }

  /// load() with the file's memory bound replaced (VoxelMapLoadOptions::max_voxels), so that the
  /// first insert reserves what the caller allows rather than what the file declares.
  static VoxelMap load(std::istream& in, const VoxelMapLoadOptions& options) {
    try {
      Settings bound;  // the caller's bound, checked by the settings' own rule
      bound.max_voxels = options.max_voxels;
      bound.validate();
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument(std::string("vmpp::VoxelMap::load: VoxelMapLoadOptions::max_voxels: ") + e.what());
    }
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const std::string what = "vmpp::VoxelMap::load";
    if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
      throw std::runtime_error(what + ": not a vmpp map file (bad magic)");
    const char* body = bytes.data() + sizeof kMagic;
    const std::size_t n_body = bytes.size() - sizeof kMagic;
    detail::ByteReader head(body, n_body, what);
    const auto version = head.get<std::uint32_t>();
    if (version != kFileVersion)
      throw std::runtime_error(what + ": unsupported file version " + std::to_string(version) + " (this build reads " +
                               std::to_string(kFileVersion) + ")");
    const auto scalar_bytes = head.get<std::uint32_t>();
    if (scalar_bytes != sizeof(Scalar))
      throw std::runtime_error(what + ": the file holds a " + std::to_string(8 * scalar_bytes) + "-bit map, not " +
                               std::to_string(8 * sizeof(Scalar)) + "-bit");
    if (head.get<std::uint32_t>() != kByteOrderMark) throw std::runtime_error(what + ": written with another byte order");
    if (n_body < 8 + 12) throw std::runtime_error(what + ": file is truncated");
    std::uint64_t stored_sum;
    std::memcpy(&stored_sum, body + n_body - 8, 8);
    if (detail::fnv1a64(body, n_body - 8) != stored_sum)
      throw std::runtime_error(what + ": checksum mismatch (the file is corrupted or truncated)");

    detail::ByteReader r(body + 12, n_body - 8 - 12, what);
    Settings st;
    st.voxel_size_m = r.get<Scalar>();
    st.points_to_first_fit = r.get<std::uint32_t>();
    st.points_to_converge = r.get<std::uint32_t>();
    st.fit.min_points = static_cast<std::size_t>(r.get<std::uint64_t>());
    st.fit.planarity_max_min_eigenvalue_m2 = r.get<Scalar>();
    st.fit.planarity_min_mid_to_min_ratio = r.get<Scalar>();
    st.fit.degenerate_eigenvalue_ratio = r.get<Scalar>();
    st.fit.compensate_noise_bias = r.get<std::uint8_t>() != 0;
    st.fit.max_slope_variance = r.get<Scalar>();
    st.fit.count_excess_scatter = r.get<std::uint8_t>() != 0;
    st.fit.excess_scatter_sigma = r.get<Scalar>();
    st.merging = r.get<std::uint8_t>() != 0;
    st.fusion = static_cast<FusionMode>(r.get<std::uint8_t>());
    st.merge_neighbourhood = r.get<std::int32_t>();
    st.coplanarity_confidence = r.get<double>();
    st.reliable_extent_ratio = r.get<Scalar>();
    st.max_normal_angle_rad = r.get<Scalar>();
    st.max_offset_m = r.get<Scalar>();
    st.max_voxels = static_cast<std::size_t>(r.get<std::uint64_t>());
    st.eviction_fraction = r.get<double>();
    st.change_hits = r.get<std::uint32_t>();
    st.change_gate_sigma = r.get<Scalar>();
    st.face_margin_sigma = r.get<Scalar>();
    st.assign_by_projection = r.get<std::uint8_t>() != 0;
    st.face_margin_shares = r.get<std::uint8_t>() != 0;
    // The file's settings as they are, before the caller's bound replaces one of them.
    try {
      st.validate();
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error(what + ": invalid settings in the file: " + e.what());
    }
    const std::size_t file_max_voxels = st.max_voxels;
    if (options.max_voxels != 0) st.max_voxels = options.max_voxels;
    // The bound's tables are reserved by the first insert, not here: what load allocates is in
    // proportion to the file, whatever max_voxels the file declares.
    VoxelMap map(st, DeferReservation{});
    map.stamp_ = r.get<std::uint32_t>();
    const auto n = r.get<std::uint64_t>();
    const std::size_t min_record = 12 + 4 + 1 + 2 + 4 + 1;
    if (n > r.remaining() / min_record) throw std::runtime_error(what + ": voxel count " + std::to_string(n) + " exceeds the file");
    if (file_max_voxels > 0 && n > file_max_voxels)
      throw std::runtime_error(what + ": the file holds " + std::to_string(n) + " voxels, more than its max_voxels (" +
                               std::to_string(file_max_voxels) + ")");
    if (options.max_voxels > 0 && n > options.max_voxels)
      throw std::runtime_error(what + ": the file holds " + std::to_string(n) +
                               " voxels, more than VoxelMapLoadOptions::max_voxels (" + std::to_string(options.max_voxels) +
                               ")");
    std::vector<std::uint32_t> roots(static_cast<std::size_t>(n));
    map.voxels_.reserve(static_cast<std::size_t>(n));
    map.payloads_.reserve(static_cast<std::size_t>(n));
    map.forest_.reserve(static_cast<std::size_t>(n));
    map.table_.reserve(static_cast<std::size_t>(n));
    for (std::size_t v = 0; v < n; ++v) {
      Voxel vx;
      std::unique_ptr<Payload> payload;
      vx.key.x = r.get<std::int32_t>();
      vx.key.y = r.get<std::int32_t>();
      vx.key.z = r.get<std::int32_t>();
      const auto id = [&what, v](const char* problem) {
        return what + ": voxel " + std::to_string(v) + ": " + problem;
      };
      for (const std::int32_t c : {vx.key.x, vx.key.y, vx.key.z})
        if (std::abs(static_cast<std::int64_t>(c)) > kMaxVoxelKeyComponent) throw std::runtime_error(id("key out of range"));
      vx.last_hit = r.get<std::uint32_t>();
      const auto state = r.get<std::uint8_t>();
      if (state > static_cast<std::uint8_t>(State::kNonPlanar)) throw std::runtime_error(id("invalid state"));
      vx.state = static_cast<State>(state);
      vx.change_score = r.get<std::int16_t>();
      roots[v] = r.get<std::uint32_t>();
      if (roots[v] >= n) throw std::runtime_error(id("root out of range"));
      if (r.get<std::uint8_t>() != 0) {
        auto pl = std::make_unique<Payload>(Vector3::Zero());
        pl->has_plane = r.get<std::uint8_t>() != 0;
        pl->reliable = r.get<std::uint8_t>() != 0;
        const auto axis = r.get<std::uint8_t>();
        if (axis > 2) throw std::runtime_error(id("invalid main axis"));
        if (r.get<std::uint8_t>() != 0) {
          const auto route_axis = r.get<std::uint8_t>();
          if (route_axis > 2) throw std::runtime_error(id("invalid main axis of the routing plane"));
          const Vector3 route_anchor = getMatrix<Vector3>(r), route_params = getMatrix<Vector3>(r);
          const Matrix3 route_cov = getMatrix<Matrix3>(r);
          const Scalar route_excess = r.get<Scalar>();
          if (!(route_anchor.allFinite() && route_params.allFinite() && route_cov.allFinite() &&
                std::isfinite(route_excess) && route_excess >= Scalar(0)))
            throw std::runtime_error(id("invalid routing plane"));
          pl->route = std::make_unique<Plane<Scalar>>(static_cast<Axis>(route_axis), route_anchor, route_params,
                                                      route_cov, route_excess);
        }
        const Vector3 anchor = getMatrix<Vector3>(r), params = getMatrix<Vector3>(r);
        const Matrix3 cov = getMatrix<Matrix3>(r);
        const Scalar excess = r.get<Scalar>();
        if (!std::isfinite(excess) || excess < Scalar(0)) throw std::runtime_error(id("invalid excess scatter"));
        pl->plane = Plane<Scalar>(static_cast<Axis>(axis), anchor, params, cov, excess);
        auto acc = getAccumulator(r);
        if (!acc) throw std::runtime_error(id("invalid moments"));
        pl->acc = *acc;
        payload = std::move(pl);
      }
      if (map.table_.find(vx.key) != VoxelHashTable::kEmpty) throw std::runtime_error(id("duplicate key"));
      map.table_.insert(vx.key, static_cast<std::uint32_t>(v));
      map.voxels_.push_back(vx);
      map.payloads_.push_back(std::move(payload));
      map.forest_.makeNode();
    }
    if (r.remaining() != 0) throw std::runtime_error(what + ": " + std::to_string(r.remaining()) + " unexpected bytes at the end");
    for (std::size_t v = 0; v < n; ++v) {
      const std::uint32_t root = roots[v];
      if (root == v) continue;
      if (roots[root] != root) throw std::runtime_error(what + ": voxel " + std::to_string(v) + ": its root is not a root");
      map.forest_.unite(root, static_cast<std::uint32_t>(v));
    }
    for (std::uint32_t v = 0; v < n; ++v) map.syncMatch(v);
    const std::string bad = map.checkInvariants();
    if (!bad.empty()) throw std::runtime_error(what + ": inconsistent map: " + bad);
    return map;
  }

  void clear() {
    table_.clear();
    voxels_.clear();
    payloads_.clear();
    forest_.clear();
    newly_converged_.clear();
    stale_.clear();
  }

 private:
  enum class State : std::uint8_t { kCollecting, kConverged, kNonPlanar };

  struct DeferReservation {};
  /// Validates the settings and leaves the tables empty (load: reserveBound() waits for an insert).
  VoxelMap(const Settings& settings, DeferReservation) : settings_(settings) {
    settings_.validate();
    coplanarity_chi2_ = static_cast<Scalar>(chiSquareQuantile(settings_.coplanarity_confidence, 3));
  }

  /// With max_voxels set, reserves every table for the bound, so that none grows after. Each
  /// reserve does nothing once its table holds the bound (a capacity comparison; the hash table's
  /// also finds its power of two), so every insert calls this.
  void reserveBound() {
    if (settings_.max_voxels == 0) return;
    const std::size_t n = settings_.max_voxels;
    voxels_.reserve(n);
    payloads_.reserve(n);
    forest_.reserve(n);
    table_.reserve(n);
    newly_converged_.reserve(n);
    stale_.reserve(n);
  }

  struct Payload {
    Plane<Scalar> plane;  // first: queries read only the plane, and only its first cache lines
    bool has_plane = false;
    bool reliable = false;  // λ_mid ≥ reliable_extent_ratio·λ_min: may take part in eq. 9
    bool stale = false;     // points added since the last fit (only within an insert; see addedPoint)
    // assign_by_projection: the fit points are keyed by while collecting (allocated with the first
    // one, so that a map without the setting pays a pointer per record; null: none yet, or not planar).
    std::unique_ptr<Plane<Scalar>> route;
    PlaneAccumulator<Scalar> acc;
    explicit Payload(const Vector3& anchor) : acc(anchor) {}
  };

  /// The hot record: a query reads its hash slot, this record and the plane it points at, three
  /// dependent loads. match and match_id cache matchRecord's rule (the father's record for a
  /// converged voxel, its own while collecting with a plane, none otherwise); syncMatch() restores
  /// them after every change of state, tree, record or has_plane, and checkInvariants() checks them.
  struct Voxel {
    VoxelKey key;
    std::uint32_t last_hit = 0;  // insert call that last added a point (eviction order)
    std::uint32_t match_id = 0;  // father id when converged, own id otherwise
    State state = State::kCollecting;
    std::int16_t change_score = 0;  // change detection: signed count of contradicting points
    const Payload* match = nullptr;  // payloads_[match_id] when it has a plane to match, else null
  };
  static_assert(sizeof(void*) != 8 || sizeof(Voxel) == 32, "a voxel record is half a cache line");

  static constexpr char kMagic[8] = {'V', 'M', 'P', 'P', 'M', 'A', 'P', '\0'};
  // 2: face_margin_sigma; 3: assign_by_projection; 4: face_margin_shares, point weights; 5: excess scatter
  static constexpr std::uint32_t kFileVersion = 5;
  static constexpr std::uint32_t kByteOrderMark = 0x01020304u;

  template <typename M>
  static void putMatrix(detail::ByteWriter& w, const M& m) {
    for (Eigen::Index i = 0; i < m.size(); ++i) w.put(static_cast<Scalar>(m.data()[i]));
  }
  template <typename M>
  static M getMatrix(detail::ByteReader& r) {
    M m;
    for (Eigen::Index i = 0; i < m.size(); ++i) m.data()[i] = r.get<Scalar>();
    return m;
  }
  static void putAccumulator(detail::ByteWriter& w, const PlaneAccumulator<Scalar>& acc) {
    const auto raw = acc.rawState();
    putMatrix(w, raw.anchor);
    putMatrix(w, raw.mean);
    putMatrix(w, raw.scatter);
    putMatrix(w, raw.cov_moments);
    w.put(raw.count);
    w.put(static_cast<std::uint8_t>(raw.anchored));
    w.put(raw.shed);
    putMatrix(w, raw.shed_cov);
  }
  static std::optional<PlaneAccumulator<Scalar>> getAccumulator(detail::ByteReader& r) {
    typename PlaneAccumulator<Scalar>::RawState raw;
    raw.anchor = getMatrix<Vector3>(r);
    raw.mean = getMatrix<Vector3>(r);
    raw.scatter = getMatrix<Matrix3>(r);
    raw.cov_moments = getMatrix<typename PlaneAccumulator<Scalar>::MomentMatrix>(r);
    raw.count = r.get<std::uint64_t>();
    raw.anchored = r.get<std::uint8_t>() != 0;
    raw.shed = r.get<Scalar>();
    raw.shed_cov = getMatrix<Eigen::Matrix<Scalar, 6, 1>>(r);
    return PlaneAccumulator<Scalar>::fromRawState(raw);
  }

  void clearKeepingCapacity() {
    table_.reset();
    voxels_.clear();
    payloads_.clear();
    forest_.clear();
    newly_converged_.clear();
    stale_.clear();
  }

  /// Keeps the voxels for which keep(voxel) is true (called once per voxel in id order), in place:
  /// ids are renumbered densely in the same order, the table and forest are rebuilt within their
  /// capacity. A tree whose root goes but which keeps members moves the father's record to its first
  /// surviving member.
  template <typename Keep>
  EvictionResult compact(Keep&& keep) {
    EvictionResult res;
    const std::size_t n = voxels_.size();
    std::vector<std::uint32_t> new_id(n, VoxelHashTable::kEmpty);
    std::uint32_t next = 0;
    for (std::size_t v = 0; v < n; ++v)
      if (keep(static_cast<const Voxel&>(voxels_[v]))) new_id[v] = next++;
    res.evicted_voxels = n - next;
    if (res.evicted_voxels == 0) return res;
    // Trees: (new root, new member) pairs of the survivors; move orphaned father records.
    std::vector<std::pair<std::uint32_t, std::uint32_t>> links;
    for (std::uint32_t r = 0; r < n; ++r) {
      if (voxels_[r].state != State::kConverged || !forest_.isRoot(r)) continue;
      std::uint32_t heir = new_id[r] != VoxelHashTable::kEmpty ? r : VoxelHashTable::kEmpty;
      forest_.forEachMember(r, [&](std::uint32_t m) {
        if (heir == VoxelHashTable::kEmpty && new_id[m] != VoxelHashTable::kEmpty) heir = m;
      });
      if (heir == VoxelHashTable::kEmpty) {
        ++res.fathers_removed;
        continue;
      }
      if (heir != r) {
        payloads_[heir] = std::move(payloads_[r]);
        ++res.fathers_rehomed;
      }
      forest_.forEachMember(r, [&](std::uint32_t m) {
        if (m != heir && new_id[m] != VoxelHashTable::kEmpty) links.emplace_back(new_id[heir], new_id[m]);
      });
    }
    for (std::size_t v = 0; v < n; ++v)
      if (new_id[v] != VoxelHashTable::kEmpty && new_id[v] != v) {
        voxels_[new_id[v]] = voxels_[v];
        payloads_[new_id[v]] = std::move(payloads_[v]);
      }
    voxels_.erase(voxels_.begin() + next, voxels_.end());
    payloads_.erase(payloads_.begin() + next, payloads_.end());
    table_.reset();
    forest_.clear();
    for (std::uint32_t v = 0; v < next; ++v) {
      table_.insert(voxels_[v].key, v);
      forest_.makeNode();
    }
    for (const auto& [root, member] : links) forest_.unite(root, member);
    for (std::uint32_t v = 0; v < next; ++v) syncMatch(v);
    // The insert's work lists follow their voxels to the new ids; evicted ones leave them.
    for (std::vector<std::uint32_t>* ids : {&newly_converged_, &stale_}) {
      std::size_t k = 0;
      for (const std::uint32_t v : *ids)
        if (new_id[v] != VoxelHashTable::kEmpty) (*ids)[k++] = new_id[v];
      ids->resize(k);
    }
    return res;
  }

  // The insert path's two entry points are defined after the class, out of line, so that a program
  // built with VMPP_EXTERN_TEMPLATES compiles them (and everything they call) once, in the file
  // that includes vmpp/explicit_instantiation.hpp, instead of in every file that inserts.
  void finishInsert(InsertResult& res);
  void insertOne(const Vector3& p, const Matrix3& cov, InsertResult& res);

  /// A point went into collecting voxel v. The fit is a function of the accumulated moments alone,
  /// so between the first fit and convergence it is refreshed once per insert (refitStale) or when
  /// something reads the plane within the insert (freshPlane), not after every point: the map
  /// after an insert is the one a refit per point gives, byte for byte, and a scan that adds 40
  /// points to a voxel costs one eigen-decomposition there instead of 40. The fits that change the
  /// voxel's state are taken at once: the first one, and the one at points_to_converge.
  void addedPoint(std::uint32_t v, InsertResult& res) {
    Payload& pl = *payloads_[v];
    const auto n = pl.acc.size();
    if (n <= settings_.points_to_first_fit || n >= settings_.points_to_converge) {
      pl.stale = false;  // before updateVoxel, which may release the payload
      updateVoxel(v, res);
    } else if (!pl.stale) {
      pl.stale = true;
      stale_.push_back(v);
    }
    if (settings_.assign_by_projection && voxels_[v].state == State::kCollecting && isRouteCount(n)) {
      freshPlane(v, res);
      Payload* q = payloads_[v].get();
      if (!q || voxels_[v].state != State::kCollecting) return;
      if (!q->has_plane) q->route.reset();
      else if (q->route) *q->route = q->plane;
      else q->route = std::make_unique<Plane<Scalar>>(q->plane);
    }
  }

  /// n = points_to_first_fit · 2^k: the counts at which a collecting voxel's routing plane is
  /// renewed (assign_by_projection).
  bool isRouteCount(std::uint64_t n) const noexcept {
    const std::uint64_t f = settings_.points_to_first_fit;
    if (n < f || n % f != 0) return false;
    const std::uint64_t m = n / f;
    return (m & (m - 1)) == 0;
  }

  /// assign_by_projection: the key of p's most likely point on the plane of voxel v (its father's
  /// when converged, its routing fit while collecting), when p is within 3σ of that plane, the
  /// plane is known better than the point there (a fit that leaves a direction open, such as one
  /// of points on a line, is not) and the key differs (returns true); otherwise leaves key and v
  /// alone.
  bool routeByProjection(const Vector3& p, const Matrix3& cov, VoxelKey& key, std::uint32_t& v) const {
    Vector3 q;
    if (!projectOntoVoxelPlane(v, p, cov, q)) return false;
    const auto routed = voxelKeyOf<Scalar>(q, settings_.voxel_size_m);
    if (!routed || *routed == key) return false;
    key = *routed;
    v = table_.find(key);
    return true;
  }

  /// p's most likely point on the plane voxel v keys by (assign_by_projection: its father's when
  /// converged, its routing fit while collecting), p − Σ_p n̂ (h / n̂ᵀΣ_p n̂), into q. False (q
  /// untouched) without such a plane, when p is not within 3σ of it (not of this surface) or within
  /// rounding of it (a point on the plane, e.g. a noise-free one on a voxel face, keeps its own
  /// place), or where the plane is known worse than the point (a fit that leaves a direction open).
  bool projectOntoVoxelPlane(std::uint32_t v, const Vector3& p, const Matrix3& cov, Vector3& q) const {
    const Voxel& vx = voxels_[v];
    const Plane<Scalar>* plane = nullptr;
    if (vx.state == State::kConverged && vx.match) plane = &vx.match->plane;
    else if (vx.state == State::kCollecting && payloads_[v] && payloads_[v]->route)
      plane = payloads_[v]->route.get();
    if (!plane) return false;
    Scalar var_plane;
    const Scalar h = plane->signedDistanceAndVariance(p, var_plane);
    const Vector3& n = plane->normal();
    const Vector3 cn = cov.template selfadjointView<Eigen::Upper>() * n;
    const Scalar var = n.dot(cn);
    if (!(var_plane <= var)) return false;
    if (!(var > Scalar(0)) || !(h * h < Scalar(9) * var) || !(h * h > Scalar(1e-6) * var)) return false;
    q = p - cn * (h / var);
    return true;
  }

  /// Voxel v's plane state as a refit per point would have left it (a stale fit is refreshed).
  void freshPlane(std::uint32_t v, InsertResult& res) {
    Payload* pl = payloads_[v].get();
    if (voxels_[v].state != State::kCollecting || !pl || !pl->stale) return;
    pl->stale = false;
    updateVoxel(v, res);
  }

  /// Refreshes every stale fit of this insert, before it ends (an eviction within the insert
  /// renumbers stale_ with the voxels).
  void refitStale(InsertResult& res) {
    for (const std::uint32_t v : stale_) freshPlane(v, res);
    stale_.clear();
  }

  /// The face margin (VoxelMapSettings::face_margin_sigma): the existing, collecting face
  /// neighbours of key (p's voxel v, or VoxelHashTable::kEmpty before it exists) that p lies within
  /// the margin of, where the surface is parallel to that face: the neighbour's plane, or v's own
  /// while the neighbour has none, has its normal within 30° of the face normal. Across other faces
  /// the margin would only mix in the neighbouring surface of an edge or a step. Writes their ids to
  /// `out` and returns how many (at most one per axis).
  std::size_t marginReceivers(std::uint32_t v, const VoxelKey& key, const Vector3& p, const Matrix3& cov,
                              InsertResult& res, std::uint32_t (&out)[3]) {
    std::size_t count = 0;
    const Scalar vs = settings_.voxel_size_m;
    // With face_margin_shares, which faces p is near is judged by its projection onto the plane
    // its voxel keys by, where there is one: the projection's distance to a face parallel to the
    // surface is the surface's, whatever p's noise along the normal. Judged by p itself, a surface
    // 1–2σ from a face shares only the points whose noise pushed them towards it.
    Vector3 d = p;
    if (marginShares() && v != VoxelHashTable::kEmpty) projectOntoVoxelPlane(v, p, cov, d);
    const Scalar k2 = settings_.face_margin_sigma * settings_.face_margin_sigma, cap2 = Scalar(0.25) * vs * vs;
    const std::int32_t k[3] = {key.x, key.y, key.z};
    const Scalar min_cos = Scalar(0.8660254037844386);  // cos 30°
    for (int a = 0; a < 3; ++a) {
      // Within min(margin, half a voxel) of the lower or the upper face, compared squared.
      const Scalar margin2 = std::min(k2 * std::max(cov(a, a), Scalar(0)), cap2);
      const Scalar lo = d(a) - static_cast<Scalar>(k[a]) * vs, hi = vs - lo;  // distances to the faces
      std::int32_t step = 0;
      if (lo < hi && lo * lo < margin2 && k[a] > -kMaxVoxelKeyComponent) step = -1;
      else if (!(lo < hi) && hi * hi < margin2 && k[a] < kMaxVoxelKeyComponent) step = 1;
      if (step == 0) continue;
      const std::uint32_t nv = table_.find(key.offset(a == 0 ? step : 0, a == 1 ? step : 0, a == 2 ? step : 0));
      if (nv == VoxelHashTable::kEmpty || voxels_[nv].state != State::kCollecting) continue;
      freshPlane(nv, res);  // the planes read here are those a refit per point would give
      const Payload& pl = *payloads_[nv];
      const Plane<Scalar>* ref = &pl.plane;
      if (!pl.has_plane) {
        if (v == VoxelHashTable::kEmpty) continue;
        freshPlane(v, res);
        ref = ownPlane(v);
      }
      if (!ref || !(std::abs(ref->normal()(a)) >= min_cos)) continue;
      out[count++] = nv;
    }
    return count;
  }

  /// Whether the face margin splits its points into shares (VoxelMapSettings::face_margin_shares,
  /// which needs the margin and merging).
  bool marginShares() const noexcept {
    return settings_.face_margin_sigma > Scalar(0) && settings_.face_margin_shares && settings_.merging;
  }

  /// Weight of each of `takers` voxels that take one point (face margin): 1/takers with shares, so
  /// that the point counts once in a father of several of them; otherwise 1 (whole copies).
  Scalar shareWeight(std::size_t takers) const noexcept {
    return marginShares() && takers > 1 ? Scalar(1) / static_cast<Scalar>(takers) : Scalar(1);
  }

  /// Adds p with weight w to each margin receiver (marginReceivers) that still collects.
  void shareWith(const std::uint32_t (&receivers)[3], std::size_t count, const Vector3& p, const Matrix3& cov,
                 Scalar w, InsertResult& res) {
    for (std::size_t i = 0; i < count; ++i) {
      const std::uint32_t nv = receivers[i];
      if (voxels_[nv].state != State::kCollecting || !payloads_[nv] || !payloads_[nv]->acc.add(p, cov, w)) continue;
      ++res.margin_shared;
      addedPoint(nv, res);
    }
  }

  /// The plane voxel v is matched against: its father's when converged, its own fit while it
  /// collects, none otherwise.
  const Plane<Scalar>* ownPlane(std::uint32_t v) const {
    const auto m = lookupVoxel(v);
    return m ? m->plane : nullptr;
  }

  /// The record voxel v is matched against and its voxel id: the father's when v is converged, its
  /// own while it collects and has a plane, none otherwise. The rule is matchRule's; lookupVoxel and
  /// prefetchPlane read it from the voxel record, so neither waits for the tree or the plane record.
  struct MatchRecord {
    const Payload* payload;
    std::uint32_t id;
    bool converged;
  };
  MatchRecord matchRecord(std::uint32_t v) const noexcept {
    const Voxel& vx = voxels_[v];
    return {vx.match, vx.match_id, vx.state == State::kConverged};
  }

  /// The rule the cache holds, from voxel v's state, tree and records (what matchRecord returns
  /// while the cache is current).
  MatchRecord matchRule(std::uint32_t v) const noexcept {
    const Voxel& vx = voxels_[v];
    if (vx.state == State::kConverged) {
      const std::uint32_t r = forest_.root(v);
      return {payloads_[r].get(), r, true};
    }
    const Payload* own = payloads_[v].get();
    return {vx.state == State::kCollecting && own && own->has_plane ? own : nullptr, v, false};
  }

  /// Sets voxel v's cached match record (Voxel::match, match_id) from matchRule.
  void syncMatch(std::uint32_t v) noexcept {
    const MatchRecord m = matchRule(v);
    voxels_[v].match = m.payload;
    voxels_[v].match_id = m.id;
  }

  /// Change detection (VoxelMapSettings::change_hits): returns true when voxel v was re-opened.
  bool observeChange(std::uint32_t v, const Vector3& p, const Matrix3& cov) {
    Voxel& vx = voxels_[v];
    const Plane<Scalar>& plane = voxels_[v].match->plane;
    Vector3 n;
    const Scalar h = plane.signedDistance(p, nullptr, &n);
    const Scalar var = n.dot(cov * n) + plane.signedDistanceVariance(p) + plane.excessScatterVariance();
    if (!(var > Scalar(0)) || !std::isfinite(h)) return false;
    const Scalar gate = settings_.change_gate_sigma;
    if (h * h > gate * gate * var) {
      vx.change_score = static_cast<std::int16_t>(vx.change_score + (h > 0 ? 1 : -1));
    } else if (vx.change_score != 0) {
      vx.change_score = static_cast<std::int16_t>(vx.change_score + (vx.change_score > 0 ? -1 : 1));
    }
    if (static_cast<std::uint32_t>(std::abs(int(vx.change_score))) < settings_.change_hits) return false;
    reopen(v);
    return true;
  }

  /// Takes converged voxel v out of its tree (a root hands the father's record to its first kid) and
  /// lets it collect afresh.
  void reopen(std::uint32_t v) {
    Voxel& vx = voxels_[v];
    const bool was_root = forest_.isRoot(v);
    auto fresh = std::make_unique<Payload>(vx.key.template centre<Scalar>(settings_.voxel_size_m));
    const std::uint32_t rest = forest_.detach(v);
    if (was_root && rest != PlaneForest::kInvalid) {
      payloads_[rest] = std::move(payloads_[v]);
      forest_.forEachMember(rest, [&](std::uint32_t m) { syncMatch(m); });  // their father's id changed
    }
    payloads_[v] = std::move(fresh);
    vx.state = State::kCollecting;
    vx.change_score = 0;
    syncMatch(v);
  }

  /// Life cycle (paper §III-C-2): fit once enough points, refit while collecting, converge or give up
  /// at the limit (with change detection on, start collecting again instead of giving up).
  void updateVoxel(std::uint32_t v, InsertResult& res) {
    Voxel& vx = voxels_[v];
    Payload& pl = *payloads_[v];
    const auto n = pl.acc.size();
    if (n < settings_.points_to_first_fit) return;
    const auto fit = pl.acc.fit(settings_.fit);
    pl.has_plane = fit && fit->planar;
    if (pl.has_plane) {
      pl.plane = fit->plane;
      pl.reliable = extentReliable(fit->eigenvalues);
    }
    if (n >= settings_.points_to_converge) {
      if (pl.has_plane) {
        vx.state = State::kConverged;
        pl.route.reset();  // a converged voxel keys by its father's plane
        newly_converged_.push_back(v);
      } else if (settings_.change_hits > 0) {
        // Change detection: not a plane may be two surfaces, one of them gone (see change_hits).
        pl = Payload(vx.key.template centre<Scalar>(settings_.voxel_size_m));
        ++res.restarted_nonplanar;
      } else {
        vx.state = State::kNonPlanar;
        payloads_[v].reset();
      }
    }
    syncMatch(v);
  }

  /// Algorithm 1: each newly converged voxel is tested against its converged neighbours' fathers.
  void mergeNewlyConverged(InsertResult& res) {
    const int nb = settings_.merge_neighbourhood;
    for (const std::uint32_t v : newly_converged_) {
      if (voxels_[v].state != State::kConverged) continue;  // re-opened within the same insert
      const VoxelKey key = voxels_[v].key;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dz = -1; dz <= 1; ++dz) {
            const int manhattan = std::abs(dx) + std::abs(dy) + std::abs(dz);
            if (manhattan == 0 || (nb == 6 && manhattan > 1) || (nb == 18 && manhattan > 2)) continue;
            if (std::abs(static_cast<std::int64_t>(key.x) + dx) > kMaxVoxelKeyComponent ||
                std::abs(static_cast<std::int64_t>(key.y) + dy) > kMaxVoxelKeyComponent ||
                std::abs(static_cast<std::int64_t>(key.z) + dz) > kMaxVoxelKeyComponent)
              continue;
            const std::uint32_t nbr = table_.find(key.offset(dx, dy, dz));
            if (nbr == VoxelHashTable::kEmpty || voxels_[nbr].state != State::kConverged) continue;
            const std::uint32_t ra = forest_.root(v), rb = forest_.root(nbr);
            if (ra == rb) continue;
            const Payload& pa = *payloads_[ra];
            const Payload& pb = *payloads_[rb];
            Coplanarity verdict;
            if (pa.reliable && pb.reliable) {
              verdict = coplanar(pa.plane, pb.plane);
            } else if (pa.reliable || pb.reliable) {
              verdict = pa.reliable ? pointsFit(pb.acc, pa.plane) : pointsFit(pa.acc, pb.plane);
            } else {
              ++res.merge_skipped_unreliable;
              continue;
            }
            switch (verdict) {
              case Coplanarity::kYes:
                fuse(ra, rb);
                ++res.merges;
                break;
              case Coplanarity::kAngle:
                ++res.merge_rejected_angle;
                break;
              case Coplanarity::kOffset:
                ++res.merge_rejected_offset;
                break;
              case Coplanarity::kChi2:
                ++res.merge_rejected_chi2;
                break;
              case Coplanarity::kResidual:
                ++res.merge_rejected_residual;
                break;
            }
          }
    }
  }

  enum class Coplanarity : std::uint8_t { kYes, kAngle, kOffset, kChi2, kResidual };

  bool extentReliable(const Vector3& eigenvalues_ascending) const {
    return eigenvalues_ascending(1) >= settings_.reliable_extent_ratio * eigenvalues_ascending(0);
  }

  /// Do the points of `acc` fit `plane`? With h̄ the signed distance of their centroid, S their
  /// scatter, σ̄² = n̂ᵀ(Σᵢ Σ_pᵢ)n̂/N the mean noise variance along n̂ and σ_f² the plane's own
  /// variance at the centroid: T = h̄²/(σ̄²/N + σ_f²) + n̂ᵀSn̂/σ̄² ~ χ²_N when they lie on it.
  Coplanarity pointsFit(const PlaneAccumulator<Scalar>& acc, const Plane<Scalar>& plane) const {
    const Scalar n_pts = acc.weight();  // N, or Σwᵢ with face-margin shares
    const Vector3 m = acc.mean();
    const Scalar h = plane.signedDistance(m);
    if (!(std::abs(h) <= settings_.max_offset_m)) return Coplanarity::kOffset;
    const Vector3 n = plane.normal();
    // With face-margin shares σ̄²/W bounds var(h̄) = n̂ᵀ(Σᵢ wᵢ²Σ_pᵢ)n̂/W² from above (PlaneAccumulator::add).
    const Scalar noise = n.dot(acc.sumOfPointCovariances() * n) / n_pts;
    if (!(noise > Scalar(0))) return Coplanarity::kResidual;
    const Scalar t = h * h / (noise / n_pts + plane.signedDistanceVariance(m)) + n.dot(acc.scatter() * n) / noise;
    const auto dof = static_cast<int>(std::min<std::uint64_t>(acc.size(), 1u << 30));
    const Scalar limit = static_cast<Scalar>(chiSquareQuantile(settings_.coplanarity_confidence, dof));
    return std::isfinite(t) && t < limit ? Coplanarity::kYes : Coplanarity::kResidual;
  }

  /// Eq. 9 at a common anchor (the midpoint) and main axis, with the physical guards.
  /// γ is invariant to the common anchor (re-anchoring maps both parameter vectors and both
  /// covariances by the same J), so the midpoint is only a well-conditioned choice.
  Coplanarity coplanar(const Plane<Scalar>& p1, const Plane<Scalar>& p2) const {
    const Vector3 n1 = p1.normal(), n2 = p2.normal();
    const Scalar cosang = std::abs(n1.dot(n2));
    if (!(cosang >= std::cos(settings_.max_normal_angle_rad))) return Coplanarity::kAngle;
    // Offset guard, evaluated where it is well conditioned: a small voxel plane extrapolated to a
    // father's anchor metres away is off by slope error × distance, so take the smaller of the two
    // anchor-to-other-plane distances (for a voxel and a father: the voxel's anchor to the father).
    const Scalar offset =
        std::min(std::abs(p1.signedDistance(p2.anchor())), std::abs(p2.signedDistance(p1.anchor())));
    if (!(offset <= settings_.max_offset_m)) return Coplanarity::kOffset;
    const Vector3 mid = Scalar(0.5) * (p1.anchor() + p2.anchor());
    const Plane<Scalar> a = p1.reanchored(mid);
    const auto b_axis = p2.withMainAxis(p1.mainAxis());
    if (!b_axis) return Coplanarity::kChi2;
    const Plane<Scalar> b = b_axis->reanchored(mid);
    const Vector3 d = a.params() - b.params();
    const Matrix3 S = a.covariance() + b.covariance();
    const Eigen::FullPivLU<Matrix3> lu(S);
    if (!lu.isInvertible()) return Coplanarity::kChi2;
    const Scalar gamma = d.dot(lu.solve(d));
    return std::isfinite(gamma) && gamma < coplanarity_chi2_ ? Coplanarity::kYes : Coplanarity::kChi2;
  }

  /// Unites the trees of roots ra and rb and fuses their planes into the winner; frees the loser's
  /// payload (kids hold no plane, covariance or moments).
  void fuse(std::uint32_t ra, std::uint32_t rb) {
    const std::uint32_t winner = forest_.unite(ra, rb, [&](std::uint32_t m) { syncMatch(m); });
    const std::uint32_t loser = winner == ra ? rb : ra;
    Payload& w = *payloads_[winner];
    Payload& l = *payloads_[loser];
    const Plane<Scalar> pw = w.plane, plo = l.plane;
    const bool acc_merged = w.acc.merge(l.acc);
    switch (settings_.fusion) {
      case FusionMode::kExact: {
        const auto fit = acc_merged ? w.acc.fit(settings_.fit) : std::nullopt;
        if (fit) {
          w.plane = fit->plane;
          w.reliable = extentReliable(fit->eigenvalues);
        }
        break;
      }
      case FusionMode::kInformation:
      case FusionMode::kTrace: {
        const auto fused = fuseParametric(pw, plo, Scalar(w.acc.size()), Scalar(l.acc.size()));
        if (fused) w.plane = *fused;
        Eigen::SelfAdjointEigenSolver<Matrix3> es;
        es.computeDirect(w.acc.pointCovariance(), Eigen::EigenvaluesOnly);
        w.reliable = w.reliable || l.reliable || extentReliable(es.eigenvalues());
        break;
      }
    }
    payloads_[loser].reset();
  }

  std::optional<Plane<Scalar>> fuseParametric(const Plane<Scalar>& p1, const Plane<Scalar>& p2, Scalar n1,
                                              Scalar n2) const {
    const Vector3 c = (n1 * p1.anchor() + n2 * p2.anchor()) / (n1 + n2);
    const Plane<Scalar> a = p1.reanchored(c);
    const auto b_axis = p2.withMainAxis(p1.mainAxis());
    if (!b_axis) return std::nullopt;
    const Plane<Scalar> b = b_axis->reanchored(c);
    // The points' excess scatter, pooled over both sets (neither fit's points are kept to refit).
    const Scalar excess = (n1 * a.excessScatterVariance() + n2 * b.excessScatterVariance()) / (n1 + n2);
    if (settings_.fusion == FusionMode::kInformation) {
      const Eigen::FullPivLU<Matrix3> la(a.covariance()), lb(b.covariance());
      if (!la.isInvertible() || !lb.isInvertible()) return std::nullopt;
      const Matrix3 ia = la.inverse(), ib = lb.inverse();
      const Eigen::FullPivLU<Matrix3> ls(ia + ib);
      if (!ls.isInvertible()) return std::nullopt;
      const Matrix3 cov = ls.inverse();
      const Vector3 x = cov * (ia * a.params() + ib * b.params());
      return Plane<Scalar>(a.mainAxis(), c, x, Scalar(0.5) * (cov + cov.transpose()), excess);
    }
    // Eq. 10–11: trace weighting.
    const Scalar ta = a.covariance().trace(), tb = b.covariance().trace();
    if (!(ta + tb > Scalar(0))) return std::nullopt;
    const Scalar wa = tb / (ta + tb), wb = ta / (ta + tb);
    return Plane<Scalar>(a.mainAxis(), c, wa * a.params() + wb * b.params(),
                         wa * wa * a.covariance() + wb * wb * b.covariance(), excess);
  }

  Settings settings_;
  Scalar coplanarity_chi2_ = Scalar(16.266);  // χ²₃ quantile of settings_.coplanarity_confidence
  VoxelHashTable table_;
  std::vector<Voxel> voxels_;  // id = forest node id
  std::vector<std::unique_ptr<Payload>> payloads_;  // by voxel id: collecting voxels and fathers only
  PlaneForest forest_;
  std::vector<std::uint32_t> newly_converged_;
  std::vector<std::uint32_t> stale_;  ///< voxels whose fit addedPoint deferred in this insert
  std::uint32_t stamp_ = 0;  // insert calls so far
};

template <typename Scalar>
void VoxelMap<Scalar>::finishInsert(InsertResult& res) {
  refitStale(res);
  res.newly_converged = newly_converged_.size();
  if (settings_.merging) mergeNewlyConverged(res);
}

template <typename Scalar>
void VoxelMap<Scalar>::insertOne(const Vector3& p, const Matrix3& cov, InsertResult& res) {
  if (!p.allFinite() || !cov.allFinite()) {
    ++res.rejected_invalid;
    return;
  }
  auto key = voxelKeyOf<Scalar>(p, settings_.voxel_size_m);
  if (!key) {
    ++res.rejected_range;
    return;
  }
  std::uint32_t v = table_.find(*key);
  if (settings_.assign_by_projection && v != VoxelHashTable::kEmpty && routeByProjection(p, cov, *key, v))
    ++res.routed;
  const bool margin = settings_.face_margin_sigma > Scalar(0);
  const bool shares = marginShares();
  std::uint32_t receivers[3];
  std::size_t shared = 0;
  Scalar w = Scalar(1);
  if (v == VoxelHashTable::kEmpty) {
    if (settings_.max_voxels > 0 && voxels_.size() >= settings_.max_voxels) {
      const auto batch = static_cast<std::size_t>(std::ceil(settings_.eviction_fraction * double(settings_.max_voxels)));
      const EvictionResult ev = evictLeastRecentlyHit(batch);
      res.evicted_voxels += ev.evicted_voxels;
    }
    // With face_margin_shares the point is split evenly between its voxel and the margin's
    // receivers (weights summing to 1), which are therefore found first.
    shared = shares ? marginReceivers(VoxelHashTable::kEmpty, *key, p, cov, res, receivers) : 0;
    w = shareWeight(shared + 1);
    v = static_cast<std::uint32_t>(voxels_.size());
    Voxel vx;
    vx.key = *key;
    vx.last_hit = stamp_;
    auto payload = std::make_unique<Payload>(key->template centre<Scalar>(settings_.voxel_size_m));
    // Validate before creating the voxel so that a rejected point leaves no empty voxel behind.
    if (!payload->acc.add(p, cov, w)) {
      ++res.rejected_invalid;
      return;
    }
    payloads_.push_back(std::move(payload));
    voxels_.push_back(vx);
    forest_.makeNode();  // node ids equal voxel ids
    table_.insert(*key, v);
    syncMatch(v);
  } else {
    Voxel& vx = voxels_[v];
    vx.last_hit = stamp_;
    if (vx.state != State::kCollecting) {
      ++res.accepted;  // a frozen voxel ignores further points (paper §III-C-2)
      if (settings_.change_hits > 0 && vx.state == State::kConverged && observeChange(v, p, cov)) ++res.reopened;
      // The receivers share the whole point: the frozen voxel takes none of it.
      shared = margin ? marginReceivers(v, *key, p, cov, res, receivers) : 0;
      if (shared > 0) shareWith(receivers, shared, p, cov, shareWeight(shared), res);
      return;
    }
    shared = shares ? marginReceivers(v, *key, p, cov, res, receivers) : 0;
    w = shareWeight(shared + 1);
    if (!payloads_[v]->acc.add(p, cov, w)) {
      ++res.rejected_invalid;
      return;
    }
  }
  ++res.accepted;
  addedPoint(v, res);
  // Whole copies: the receivers as the voxel is after taking the point.
  if (margin && !shares) shared = marginReceivers(v, *key, p, cov, res, receivers);
  if (shared > 0) shareWith(receivers, shared, p, cov, w, res);
}

using VoxelMapf = VoxelMap<float>;
using VoxelMapd = VoxelMap<double>;

#if defined(VMPP_EXTERN_TEMPLATES)
// Compiled once, by the file that includes vmpp/explicit_instantiation.hpp (see there): the other
// files of the program instantiate only VoxelMap's inline members, not the insert path.
extern template class VoxelMap<float>;
extern template class VoxelMap<double>;
#endif

}  // namespace vmpp
