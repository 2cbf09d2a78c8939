#include "model/core/pose_fidelity.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include "absl/strings/str_format.h"
#include "model/core/copy_retarget.h"
#include "model/core/foot_contacts.h"
#include "model/core/reference_pose.h"
#include "model/core/status_macros.h"

namespace retarget {

const std::array<const char*, kFidelitySegmentCount> kFidelitySegmentNames = {
    "left thigh",     "left shin",       "left foot",  "right thigh",   "right shin",
    "right foot",     "left upper arm",  "left forearm", "right upper arm", "right forearm",
    "hips to neck",   "neck to head"};

namespace {

constexpr std::array<std::pair<int, int>, kFidelitySegmentCount> kSegments = {{
    {kLeftUpLeg, kLeftLeg},     {kLeftLeg, kLeftFoot},       {kLeftFoot, kLeftToeBase},
    {kRightUpLeg, kRightLeg},   {kRightLeg, kRightFoot},     {kRightFoot, kRightToeBase},
    {kLeftArm, kLeftForeArm},   {kLeftForeArm, kLeftHand},   {kRightArm, kRightForeArm},
    {kRightForeArm, kRightHand}, {kHips, kNeck},             {kNeck, kHead},
}};

// The unit eigenvector of the largest eigenvalue of a symmetric 4x4 matrix
// (cyclic Jacobi rotations).
std::array<double, 4> LargestEigenvector(std::array<std::array<double, 4>, 4> a) {
  std::array<std::array<double, 4>, 4> v{};
  for (int i = 0; i < 4; ++i) v[i][i] = 1.0;
  for (int sweep = 0; sweep < 50; ++sweep) {
    double off = 0.0;
    for (int p = 0; p < 4; ++p)
      for (int q = p + 1; q < 4; ++q) off += a[p][q] * a[p][q];
    if (off < 1e-30) break;
    for (int p = 0; p < 4; ++p) {
      for (int q = p + 1; q < 4; ++q) {
        if (std::abs(a[p][q]) < 1e-300) continue;
        const double theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
        const double t = (theta >= 0 ? 1.0 : -1.0) / (std::abs(theta) + std::sqrt(theta * theta + 1));
        const double c = 1.0 / std::sqrt(t * t + 1);
        const double s = t * c;
        for (int k = 0; k < 4; ++k) {
          const double akp = a[k][p], akq = a[k][q];
          a[k][p] = c * akp - s * akq;
          a[k][q] = s * akp + c * akq;
        }
        for (int k = 0; k < 4; ++k) {
          const double apk = a[p][k], aqk = a[q][k];
          a[p][k] = c * apk - s * aqk;
          a[q][k] = s * apk + c * aqk;
        }
        for (int k = 0; k < 4; ++k) {
          const double vkp = v[k][p], vkq = v[k][q];
          v[k][p] = c * vkp - s * vkq;
          v[k][q] = s * vkp + c * vkq;
        }
      }
    }
  }
  int best = 0;
  for (int i = 1; i < 4; ++i) {
    if (a[i][i] > a[best][best]) best = i;
  }
  return {v[0][best], v[1][best], v[2][best], v[3][best]};
}

// The rotation R maximising sum r . (R s) over the pairs (Horn's quaternion).
glm::dquat BestRotation(const std::vector<glm::dvec3>& s, const std::vector<glm::dvec3>& r) {
  double m[3][3] = {};
  for (size_t i = 0; i < s.size(); ++i)
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) m[a][b] += s[i][a] * r[i][b];
  const double sxx = m[0][0], sxy = m[0][1], sxz = m[0][2], syx = m[1][0], syy = m[1][1],
               syz = m[1][2], szx = m[2][0], szy = m[2][1], szz = m[2][2];
  const std::array<std::array<double, 4>, 4> n = {{
      {sxx + syy + szz, syz - szy, szx - sxz, sxy - syx},
      {syz - szy, sxx - syy - szz, sxy + syx, szx + sxz},
      {szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy},
      {sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz},
  }};
  const std::array<double, 4> q = LargestEigenvector(n);
  return glm::normalize(glm::dquat(q[0], q[1], q[2], q[3]));
}

struct Side {
  std::vector<Transform> world;  // canonical, frame-major
  glm::dvec3 up;
  double leg = 0.0;
  double floor = 0.0;  // along up
};

absl::StatusOr<Side> Measure(const Animation& animation, const JointMap& map, bool own_floor) {
  ASSIGN_OR_RETURN(const ReferencePose reference,
                   FindReferencePose(animation.skeleton, map, &animation.motion));
  Side side;
  side.world = CanonicalWorldTransforms(animation.skeleton, map, animation.motion);
  side.up = reference.up;
  // Leg length in the reference pose.
  Skeleton posed = animation.skeleton;
  for (int j = 0; j < posed.size(); ++j) posed.joints[j].rest.rotation = reference.local_rotations[j];
  const auto rest = CanonicalRestTransforms(posed, map);
  side.leg = glm::length(rest[kLeftLeg].translation - rest[kLeftUpLeg].translation) +
             glm::length(rest[kLeftFoot].translation - rest[kLeftLeg].translation);
  if (own_floor) {
    side.floor = reference.floor;
  } else {
    side.floor = ClipFloor(side.world, side.up);
  }
  return side;
}

}  // namespace

absl::StatusOr<PoseFidelity> ScorePoseFidelity(const Animation& source, const JointMap& source_map,
                                               const Animation& result,
                                               const JointMap& result_map) {
  RETURN_IF_ERROR(source.motion.Validate(source.skeleton));
  RETURN_IF_ERROR(result.motion.Validate(result.skeleton));
  const int frames = source.motion.frame_count();
  if (frames != result.motion.frame_count() || frames == 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "the source has %d frames and the result %d; a score needs the same, non-zero count",
        frames, result.motion.frame_count()));
  }
  ASSIGN_OR_RETURN(const Side src, Measure(source, source_map, /*own_floor=*/false));
  ASSIGN_OR_RETURN(const Side res, Measure(result, result_map, /*own_floor=*/true));
  std::vector<glm::dvec3> s_dirs, r_dirs;
  std::vector<int> segment_of;
  for (int f = 0; f < frames; ++f) {
    const Transform* s = &src.world[static_cast<size_t>(f) * kCanonicalJointCount];
    const Transform* r = &res.world[static_cast<size_t>(f) * kCanonicalJointCount];
    for (int k = 0; k < kFidelitySegmentCount; ++k) {
      const auto& [a, b] = kSegments[k];
      const glm::dvec3 sd = s[b].translation - s[a].translation;
      const glm::dvec3 rd = r[b].translation - r[a].translation;
      if (!(glm::length(sd) > 0.0) || !(glm::length(rd) > 0.0)) continue;
      s_dirs.push_back(glm::normalize(sd));
      r_dirs.push_back(glm::normalize(rd));
      segment_of.push_back(k);
    }
  }
  PoseFidelity out;
  out.frames = frames;
  const glm::dquat align = BestRotation(s_dirs, r_dirs);
  std::vector<double> errors;
  errors.reserve(s_dirs.size());
  double sum = 0.0;
  std::array<int, kFidelitySegmentCount> segment_count{};
  for (size_t i = 0; i < s_dirs.size(); ++i) {
    const double c = std::clamp(glm::dot(align * s_dirs[i], r_dirs[i]), -1.0, 1.0);
    errors.push_back(std::acos(c) * 180.0 / 3.14159265358979323846);
    sum += errors.back();
    out.segment_error_mean_deg[segment_of[i]] += errors.back();
    ++segment_count[segment_of[i]];
  }
  for (int k = 0; k < kFidelitySegmentCount; ++k) {
    if (segment_count[k] > 0) out.segment_error_mean_deg[k] /= segment_count[k];
  }
  if (!errors.empty()) {
    out.limb_error_mean_deg = sum / static_cast<double>(errors.size());
    std::sort(errors.begin(), errors.end());
    out.limb_error_p95_deg = errors[std::min(errors.size() - 1, errors.size() * 95 / 100)];
  }
  int source_up = 0, result_up = 0, on_floor = 0, both_on_floor = 0;
  for (int f = 0; f < frames; ++f) {
    const Transform* s = &src.world[static_cast<size_t>(f) * kCanonicalJointCount];
    const Transform* r = &res.world[static_cast<size_t>(f) * kCanonicalJointCount];
    source_up += glm::dot(s[kHead].translation - s[kHips].translation, src.up) > 0.0;
    result_up += glm::dot(r[kHead].translation - r[kHips].translation, res.up) > 0.0;
    if (std::abs(LowestFoot(s, src.up) - src.floor) <= kOnFloorLegs * src.leg) {
      ++on_floor;
      both_on_floor += std::abs(LowestFoot(r, res.up) - res.floor) <= kOnFloorLegs * res.leg;
    }
  }
  // Contact slide: where a source foot is planted (on its floor and still),
  // how fast the result's same foot moves along its floor.
  const double fps = source.motion.fps > 0.0 ? source.motion.fps : 30.0;
  double source_slide = 0.0, result_slide = 0.0;
  int contact_steps = 0;
  for (int f = 1; f < frames; ++f) {
    const Transform* s0 = &src.world[static_cast<size_t>(f - 1) * kCanonicalJointCount];
    const Transform* s1 = &src.world[static_cast<size_t>(f) * kCanonicalJointCount];
    const Transform* r0 = &res.world[static_cast<size_t>(f - 1) * kCanonicalJointCount];
    const Transform* r1 = &res.world[static_cast<size_t>(f) * kCanonicalJointCount];
    for (const int foot : {kLeftFoot, kRightFoot}) {
      const std::optional<double> planted =
          PlantedFootSpeed(s0, s1, foot, src.up, src.floor, src.leg, fps);
      if (!planted) continue;
      source_slide += *planted;
      const glm::dvec3 moved = r1[foot].translation - r0[foot].translation;
      result_slide += glm::length(moved - glm::dot(moved, res.up) * res.up) * fps / res.leg;
      ++contact_steps;
    }
  }
  if (contact_steps > 0) {
    out.source_contact_slide = source_slide / contact_steps;
    out.result_contact_slide = result_slide / contact_steps;
  }
  out.source_upright = static_cast<double>(source_up) / frames;
  out.result_upright = static_cast<double>(result_up) / frames;
  if (on_floor > 0) out.feet_on_floor = static_cast<double>(both_on_floor) / on_floor;
  return out;
}

}  // namespace retarget
