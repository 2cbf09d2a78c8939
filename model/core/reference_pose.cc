#include "model/core/reference_pose.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/copy_retarget.h"
#include "model/core/foot_contacts.h"
#include "model/core/forward_kinematics.h"
#include "model/core/rotation.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

using Positions = std::array<glm::dvec3, kCanonicalJointCount>;

constexpr double kPi = 3.14159265358979323846;
// A T-pose taken as it is: spine and legs within this of the up axis, arms
// within kTPoseArmDeg of the shoulder line. Wide enough for a character's own
// T-pose (Mixamo's legs are a few degrees apart, its spine leans), narrow
// enough that an A-pose (arms 45 deg down) or a relaxed stance is turned.
constexpr double kTPoseSpineDeg = 20.0;
constexpr double kTPoseArmDeg = 25.0;
// A motion frame taken as it is must be a stricter T-pose (a calibration pose):
// a jumping jack's arms-out frame has its legs apart.
constexpr double kTPoseFrameDeg = 10.0;
// Standing: spine within 30 deg of an axis, legs within 35 deg of straight
// down (a walk's passing frame, a relaxed stance).
constexpr double kStandingSpineDeg = 30.0;
constexpr double kStandingLegDeg = 35.0;
// A facing within this of a world axis is that axis exactly (rigs built facing
// an axis stay exact: no rotation of rounding size is introduced).
constexpr double kAxisSnapDeg = 1.0;
// The Head joint sits at about this fraction of the crown's height (0.87 for
// the procedural body, 0.86-0.9 for the Mixamo characters).
constexpr double kHeadHeightFraction = 0.87;

double AngleDeg(const glm::dvec3& a, const glm::dvec3& b) {
  const double la = glm::length(a);
  const double lb = glm::length(b);
  if (!(la > 0.0) || !(lb > 0.0)) return 180.0;
  return std::acos(std::clamp(glm::dot(a, b) / (la * lb), -1.0, 1.0)) * 180.0 / kPi;
}

// The signed world axis nearest `v` (+Y for a zero vector).
glm::dvec3 NearestAxis(const glm::dvec3& v) {
  int best = 1;
  for (int i = 0; i < 3; ++i) {
    if (std::abs(v[i]) > std::abs(v[best])) best = i;
  }
  glm::dvec3 axis(0.0);
  axis[best] = v[best] < 0.0 ? -1.0 : 1.0;
  return axis;
}

glm::dvec3 Horizontal(const glm::dvec3& v, const glm::dvec3& up) { return v - up * glm::dot(v, up); }

// The rotation taking the frame (x along `x`, y along `y`, orthogonalised,
// y exact) onto the frame (x along `tx`, y along `ty`).
glm::dquat FrameRotation(const glm::dvec3& x, const glm::dvec3& y, const glm::dvec3& tx,
                         const glm::dvec3& ty) {
  auto basis = [](const glm::dvec3& bx, const glm::dvec3& by) {
    const glm::dvec3 ny = glm::normalize(by);
    const glm::dvec3 nx = glm::normalize(bx - ny * glm::dot(bx, ny));
    return glm::dmat3(nx, ny, glm::cross(nx, ny));
  };
  const glm::dmat3 from = basis(x, y);
  const glm::dmat3 to = basis(tx, ty);
  return glm::normalize(glm::quat_cast(to * glm::transpose(from)));
}

// A pose of the whole skeleton as local rotations (translations: the
// skeleton's rest, or a frame's where `translations` is given).
struct Pose {
  std::vector<glm::dquat> rotations;
  std::vector<glm::dvec3> translations;
};

Pose ZeroPose(const Skeleton& skeleton) {
  Pose pose;
  for (const Joint& joint : skeleton.joints) {
    pose.rotations.push_back(joint.rest.rotation);
    pose.translations.push_back(joint.rest.translation);
  }
  return pose;
}

Pose FramePose(const Skeleton& skeleton, const Motion& motion, int frame) {
  Pose pose;
  for (int j = 0; j < skeleton.size(); ++j) {
    pose.rotations.push_back(motion.rotation(frame, j));
    pose.translations.push_back(motion.translation(frame, j));
  }
  return pose;
}

std::vector<Transform> PoseWorld(const Skeleton& skeleton, const Pose& pose) {
  std::vector<Transform> world(skeleton.joints.size());
  for (int j = 0; j < skeleton.size(); ++j) {
    const Joint& joint = skeleton.joints[j];
    Transform local = joint.rest;
    local.rotation = pose.rotations[j];
    local.translation = pose.translations[j];
    world[j] = Compose(joint.parent < 0 ? skeleton.root_parent : world[joint.parent], local);
  }
  return world;
}

std::array<Transform, kCanonicalJointCount> CanonicalTransforms(
    const JointMap& map, const std::vector<Transform>& world) {
  std::array<Transform, kCanonicalJointCount> canonical;
  CanonicalFromWorld(map, world, canonical.data());
  return canonical;
}

Positions CanonicalPositions(const JointMap& map, const std::vector<Transform>& world) {
  const std::array<Transform, kCanonicalJointCount> canonical = CanonicalTransforms(map, world);
  Positions out;
  for (int c = 0; c < kCanonicalJointCount; ++c) out[c] = canonical[c].translation;
  return out;
}

// What a pose of the canonical joints is: standing, a T-pose, and along which
// axes.
struct Stance {
  bool standing = false;
  bool tpose = false;
  bool strict_tpose = false;  // within kTPoseFrameDeg everywhere
  glm::dvec3 up{0, 1, 0};
  glm::dvec3 facing{0, 0, 1};  // exact horizontal facing (unit), when has_facing
  bool has_facing = false;
};

Stance Classify(const Positions& p) {
  Stance s;
  const glm::dvec3 spine = p[kNeck] - p[kHips];
  s.up = NearestAxis(spine);
  const double spine_deg = AngleDeg(spine, s.up);
  const double legs_deg = std::max(AngleDeg(p[kLeftFoot] - p[kLeftUpLeg], -s.up),
                                   AngleDeg(p[kRightFoot] - p[kRightUpLeg], -s.up));
  s.standing = spine_deg <= kStandingSpineDeg && legs_deg <= kStandingLegDeg;
  const glm::dvec3 left =
      Horizontal((p[kLeftUpLeg] - p[kRightUpLeg]) + (p[kLeftArm] - p[kRightArm]), s.up);
  const double body = glm::length(spine);
  if (!(glm::length(left) > 1e-3 * body)) return s;
  const glm::dvec3 l = glm::normalize(left);
  s.facing = glm::cross(l, s.up);
  s.has_facing = true;
  const double arms_deg = std::max(AngleDeg(p[kLeftHand] - p[kLeftArm], l),
                                   AngleDeg(p[kRightHand] - p[kRightArm], -l));
  s.tpose = s.standing && spine_deg <= kTPoseSpineDeg && legs_deg <= kTPoseSpineDeg &&
            arms_deg <= kTPoseArmDeg;
  // A frame taken as it is must have each bone straight, not only each limb's
  // line: a dance's arms-out frame with a bent knee under the hip keeps its
  // hip-to-ankle line vertical while the thigh is 27 degrees off.
  double bones_deg = 0.0;
  for (const int upleg : {kLeftUpLeg, kRightUpLeg}) {
    bones_deg = std::max({bones_deg, AngleDeg(p[upleg + 1] - p[upleg], -s.up),
                          AngleDeg(p[upleg + 2] - p[upleg + 1], -s.up)});
  }
  for (const auto& [arm, out] : {std::pair{kLeftArm, l}, std::pair{kRightArm, -l}}) {
    bones_deg = std::max({bones_deg, AngleDeg(p[arm + 1] - p[arm], out),
                          AngleDeg(p[arm + 2] - p[arm + 1], out)});
  }
  s.strict_tpose = s.tpose && std::max({spine_deg, legs_deg, arms_deg, bones_deg}) <= kTPoseFrameDeg;
  return s;
}

Stance ClassifyPose(const Skeleton& skeleton, const JointMap& map, const Pose& pose) {
  return Classify(CanonicalPositions(map, PoseWorld(skeleton, pose)));
}

// Per side (left, right), the median pitch of the ankle-to-toe line above the
// floor plane (radians along `up`; negative: the toe below the ankle) over the
// frames where that foot is planted (PlantedFootSpeed on the clip's floor,
// foot_contacts.h). A capture's standing
// frame can catch a foot on its toes or heel; its planted frames show how the
// file's foot lies flat. None where the foot is never planted.
std::array<std::optional<double>, 2> PlantedFootPitch(const Skeleton& skeleton,
                                                      const JointMap& map, const Motion& motion,
                                                      const glm::dvec3& up) {
  std::array<std::optional<double>, 2> out;
  const int frames = motion.frame_count();
  if (frames < 2) return out;
  const std::vector<Transform> world = CanonicalWorldTransforms(skeleton, map, motion);
  const auto at = [&](int f, int c) {
    return world[static_cast<size_t>(f) * kCanonicalJointCount + c].translation;
  };
  const double leg = glm::length(at(0, kLeftLeg) - at(0, kLeftUpLeg)) +
                     glm::length(at(0, kLeftFoot) - at(0, kLeftLeg));
  if (!(leg > 0.0)) return out;
  const double floor = ClipFloor(world, up);
  const double fps = motion.fps > 0.0 ? motion.fps : 30.0;
  const auto frame = [&](int f) { return &world[static_cast<size_t>(f) * kCanonicalJointCount]; };
  for (int side = 0; side < 2; ++side) {
    const int foot = side == 0 ? kLeftFoot : kRightFoot;
    std::vector<double> pitches;
    for (int f = 1; f < frames; ++f) {
      const glm::dvec3 toe = at(f, foot + 1) - at(f, foot);
      if (!PlantedFootSpeed(frame(f - 1), frame(f), foot, up, floor, leg, fps) ||
          !(glm::length(toe) > 0.0)) {
        continue;
      }
      pitches.push_back(std::asin(std::clamp(glm::dot(glm::normalize(toe), up), -1.0, 1.0)));
    }
    if (pitches.empty()) continue;
    std::nth_element(pitches.begin(), pitches.begin() + pitches.size() / 2, pitches.end());
    out[side] = pitches[pitches.size() / 2];
  }
  return out;
}

// Turns a pose into a standing T-pose along `up`, facing `forward` (both file
// world axes): the hips and the chest by their up and left lines, every other
// canonical bone by the smallest rotation onto its canonical direction, the
// feet turned to face forward at `foot_pitch` where one is given (how the foot
// lies flat, PlantedFootPitch), else with the pose's own pitch (flat on the
// floor in a standing frame). Joints that are not canonical keep their local
// rotations.
class Straightener {
 public:
  Straightener(const Skeleton& skeleton, const JointMap& map, Pose pose, const glm::dvec3& up,
               const glm::dvec3& forward,
               const std::array<std::optional<double>, 2>& foot_pitch = {})
      : skeleton_(skeleton),
        map_(map),
        pose_(std::move(pose)),
        up_(up),
        forward_(forward),
        foot_pitch_(foot_pitch),
        left_(glm::cross(up, forward)),
        start_(CanonicalPositions(map, PoseWorld(skeleton, pose_))),
        done_(skeleton.size(), false) {}

  Pose Run() {
    Refresh();
    AlignFrame(kHips, FirstDistinct({kSpine, kSpine1, kSpine2, kNeck}), kLeftUpLeg, kRightUpLeg);
    for (int c : {kSpine, kSpine1}) Swing(c, NextDistinct(c, {kSpine1, kSpine2, kNeck}), up_);
    AlignFrame(kSpine2, FirstDistinct({kNeck, kHead}), kLeftArm, kRightArm);
    Swing(kNeck, kHead, up_);
    SwingHeadToEnd();
    for (int side = 0; side < 2; ++side) {
      const int upleg = side == 0 ? kLeftUpLeg : kRightUpLeg;
      Swing(upleg, upleg + 1, -up_);
      Swing(upleg + 1, upleg + 2, -up_);
      const glm::dvec3 foot = start_[upleg + 3] - start_[upleg + 2];
      const glm::dvec3 flat = Horizontal(foot, up_);
      if (const std::optional<double> pitch = foot_pitch_[side]) {
        Swing(upleg + 2, upleg + 3, forward_ * std::cos(*pitch) + up_ * std::sin(*pitch));
      } else if (glm::length(flat) > 1e-6 * glm::length(foot)) {
        Swing(upleg + 2, upleg + 3,
              glm::normalize(forward_ * glm::length(flat) + up_ * glm::dot(foot, up_)));
      }
      const int shoulder = side == 0 ? kLeftShoulder : kRightShoulder;
      const glm::dvec3 out = side == 0 ? left_ : -left_;
      for (int c = shoulder; c < shoulder + 3; ++c) Swing(c, c + 1, out);
    }
    return pose_;
  }

 private:
  void Refresh() {
    world_ = PoseWorld(skeleton_, pose_);
    positions_ = CanonicalPositions(map_, world_);
  }
  int Joint(int c) const { return map_.bindings[c].joint; }
  // The first of `candidates` whose position differs from the hips'.
  int FirstDistinct(std::initializer_list<int> candidates) const {
    return NextDistinct(kHips, candidates);
  }
  int NextDistinct(int from, std::initializer_list<int> candidates) const {
    const double scale = glm::length(start_[kNeck] - start_[kHips]);
    for (int c : candidates) {
      if (glm::length(start_[c] - start_[from]) > 1e-3 * scale) return c;
    }
    return *(candidates.end() - 1);
  }
  void SetWorldRotation(int joint, const glm::dquat& world) {
    const int parent = skeleton_.joints[joint].parent;
    const glm::dquat parent_world =
        parent < 0 ? skeleton_.root_parent.rotation : world_[parent].rotation;
    pose_.rotations[joint] = glm::normalize(glm::inverse(parent_world) * world);
    done_[joint] = true;
    Refresh();
  }
  // Turns canonical joint c's file joint so that the point `to` lies along
  // `direction` from it.
  void SwingPoint(int c, const glm::dvec3& to, const glm::dvec3& direction) {
    const int joint = Joint(c);
    if (done_[joint]) return;
    const glm::dvec3 bone = to - positions_[c];
    if (!(glm::length(bone) > 0.0)) return;
    SetWorldRotation(joint, SmallestRotation(glm::normalize(bone), direction) *
                                world_[joint].rotation);
  }
  void Swing(int c, int child, const glm::dvec3& direction) {
    if (Joint(child) == Joint(c)) return;  // synthesized inside this bone
    SwingPoint(c, positions_[child], direction);
  }
  void SwingHeadToEnd() {
    const int head = Joint(kHead);
    const std::vector<int> children = skeleton_.Children(head);
    glm::dvec3 end(0.0);
    if (skeleton_.joints[head].end_site) {
      end = world_[head].Apply(*skeleton_.joints[head].end_site);
    } else if (children.size() == 1) {
      end = world_[children[0]].translation;
    } else {
      return;  // no crown to aim: the head keeps its pose on the neck
    }
    if (glm::length(end - positions_[kHead]) < 1e-6) return;
    SwingPoint(kHead, end, up_);
  }
  // Sets canonical joint c's world rotation from two lines: c -> up_joint
  // along up, right_joint -> left_joint along left.
  void AlignFrame(int c, int up_joint, int left_joint, int right_joint) {
    const int joint = Joint(c);
    if (done_[joint]) return;
    const glm::dquat inverse = glm::inverse(world_[joint].rotation);
    const glm::dvec3 up_local = inverse * (positions_[up_joint] - positions_[c]);
    const glm::dvec3 left_local = inverse * (positions_[left_joint] - positions_[right_joint]);
    if (!(glm::length(up_local) > 0.0) || !(glm::length(left_local) > 0.0)) return;
    SetWorldRotation(joint, FrameRotation(left_local, up_local, left_, up_));
  }

  const Skeleton& skeleton_;
  const JointMap& map_;
  Pose pose_;
  const glm::dvec3 up_, forward_;
  const std::array<std::optional<double>, 2> foot_pitch_;  // per side, or the pose's
  const glm::dvec3 left_;
  const Positions start_;  // the pose's canonical positions before any turn
  std::vector<bool> done_;
  std::vector<Transform> world_;
  Positions positions_;
};

struct UnitGuess {
  double centimetres_per_unit;
  std::string name;
};

UnitGuess GuessUnit(double height) {
  struct Known {
    const char* name;
    double cm;
  };
  // A person's height, 90-250 cm, in each unit; the ranges do not overlap.
  for (const Known& k : {Known{"cm", 1.0}, Known{"m", 100.0}, Known{"mm", 0.1},
                         Known{"inch", 2.54}}) {
    const double cm = height * k.cm;
    if (cm >= 90.0 && cm <= 250.0) return {k.cm, k.name};
  }
  return {170.0 / height,
          absl::StrFormat("none (the body is %.4g units tall: taken as 170 cm)", height)};
}

}  // namespace

std::string ReferenceSourceName(ReferenceSource source) {
  switch (source) {
    case ReferenceSource::kZeroPose:
      return "the zero pose";
    case ReferenceSource::kGivenFrame:
      return "the given frame";
    case ReferenceSource::kTPoseFrame:
      return "a T-pose frame";
    case ReferenceSource::kDerivedFromGiven:
      return "the given frame, straightened";
    case ReferenceSource::kDerivedFromFrame:
      return "a standing frame, straightened";
    case ReferenceSource::kDerivedFromZeroPose:
      return "the zero pose, straightened";
  }
  return "?";
}

bool ReferencePose::IsIdentity() const {
  return source == ReferenceSource::kZeroPose && up == glm::dvec3(0, 1, 0) &&
         forward == glm::dvec3(0, 0, 1) && centimetres_per_unit == 1.0;
}

absl::StatusOr<ReferencePose> FindReferencePose(const Skeleton& skeleton, const JointMap& map,
                                                const Motion* motion,
                                                const ReferenceOptions& options) {
  RETURN_IF_ERROR(ValidateJointMap(skeleton, map, "reference pose"));
  const int frames = motion == nullptr ? 0 : motion->frame_count();
  if (motion != nullptr && motion->joint_count != skeleton.size()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "reference pose: the motion has %d joints, the skeleton %d", motion->joint_count,
        skeleton.size()));
  }
  if (options.pose != nullptr &&
      (options.frame >= 0 || options.pose->joint_count != skeleton.size() ||
       options.pose->frame_count() == 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "reference pose: a given pose needs one frame of the %d-joint skeleton and no reference "
        "frame beside it",
        skeleton.size()));
  }
  if (options.frame >= 0 && options.frame >= frames) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "reference frame %d does not exist: the motion has %d frames", options.frame, frames));
  }

  ReferencePose ref;
  Pose pose;
  Stance stance;
  bool straighten = false;
  bool turned_upright = false;
  const Pose zero = ZeroPose(skeleton);
  const Stance zero_stance = ClassifyPose(skeleton, map, zero);
  auto frame_stance = [&](int f) { return ClassifyPose(skeleton, map, FramePose(skeleton, *motion, f)); };
  // The motion's first standing frame (-1: none), found once by whichever
  // rule scans first.
  int first_standing = -2;  // not yet known
  auto first_standing_frame = [&] {
    for (int f = 0; f < frames && first_standing == -2; ++f) {
      if (frame_stance(f).standing) first_standing = f;
    }
    if (first_standing == -2) first_standing = -1;
    return first_standing;
  };

  if (options.frame >= 0 || options.pose != nullptr) {
    pose = options.pose != nullptr ? FramePose(skeleton, *options.pose, 0)
                                   : FramePose(skeleton, *motion, options.frame);
    stance = ClassifyPose(skeleton, map, pose);
    ref.frame = options.frame;
    straighten = !stance.strict_tpose;
    ref.source = straighten ? ReferenceSource::kDerivedFromGiven : ReferenceSource::kGivenFrame;
    ref.doubtful = !stance.standing;
  } else if (zero_stance.tpose) {
    pose = zero;
    stance = zero_stance;
    ref.source = ReferenceSource::kZeroPose;
    // A zero pose that lies in a world where the performer stands along
    // another axis is turned upright as a whole.
    if (const int f = first_standing_frame(); f >= 0) {
      const Stance s = frame_stance(f);
      if (s.up != zero_stance.up) {
        const glm::dquat turn = SmallestRotation(zero_stance.up, s.up);
        const glm::dquat rp = skeleton.root_parent.rotation;
        pose.rotations[0] = glm::normalize(glm::inverse(rp) * turn * rp * pose.rotations[0]);
        stance = ClassifyPose(skeleton, map, pose);
        turned_upright = true;
      }
    }
  } else {
    // A T-pose frame is a standing one, so this scan also finds the first
    // standing frame when it stops early.
    int tpose_frame = -1;
    int standing_frame = -1;
    for (int f = 0; f < frames && tpose_frame < 0; ++f) {
      const Stance s = frame_stance(f);
      if (s.strict_tpose) tpose_frame = f;
      if (s.standing && standing_frame < 0) standing_frame = f;
    }
    first_standing = standing_frame;
    if (tpose_frame >= 0) {
      pose = FramePose(skeleton, *motion, tpose_frame);
      ref.source = ReferenceSource::kTPoseFrame;
      ref.frame = tpose_frame;
    } else if (standing_frame >= 0 || frames > 0) {
      ref.frame = standing_frame >= 0 ? standing_frame : 0;
      pose = FramePose(skeleton, *motion, ref.frame);
      ref.source = ReferenceSource::kDerivedFromFrame;
      straighten = true;
      ref.doubtful = standing_frame < 0;
    } else {
      pose = zero;
      ref.source = ReferenceSource::kDerivedFromZeroPose;
      straighten = true;
      ref.doubtful = !zero_stance.standing;
    }
    stance = ClassifyPose(skeleton, map, pose);
  }
  // Position channels on joints other than the root keep their rest offsets in
  // the reference (a 6-channel file's bone lengths are its OFFSETs), but the
  // root's translation is the motion's, not part of the pose.
  pose.translations = zero.translations;

  ref.up = stance.up;
  const glm::dvec3 facing =
      stance.has_facing ? stance.facing : glm::cross(glm::dvec3(1, 0, 0), ref.up);
  ref.forward = NearestAxis(Horizontal(facing, ref.up));
  if (glm::dot(ref.forward, ref.up) != 0.0) {  // no facing: any axis on the ground
    ref.forward = NearestAxis(glm::cross(ref.up, glm::dvec3(ref.up.y, ref.up.z, ref.up.x)));
  }
  if (straighten) {
    const std::array<std::optional<double>, 2> foot_pitch =
        frames > 0 ? PlantedFootPitch(skeleton, map, *motion, ref.up)
                   : std::array<std::optional<double>, 2>{};
    pose = Straightener(skeleton, map, std::move(pose), ref.up, ref.forward, foot_pitch).Run();
  } else if (stance.has_facing && AngleDeg(facing, ref.forward) > kAxisSnapDeg) {
    ref.forward = glm::normalize(facing);  // the pose's own facing, exactly
  }
  ref.local_rotations = pose.rotations;
  ref.straightened = straighten;

  // Height: the Head joint above the lowest foot or toe, along up.
  const auto posed = CanonicalTransforms(map, PoseWorld(skeleton, pose));
  const double ground = LowestFoot(posed.data(), ref.up);
  const double head = glm::dot(posed[kHead].translation, ref.up) - ground;
  if (!(head > 0.0) || !std::isfinite(head)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "reference pose: the head is not above the feet (%g) in %s; name a standing frame "
        "with --source-reference-frame / --target-reference-frame",
        head, ReferenceSourceName(ref.source)));
  }
  ref.body_height = head / kHeadHeightFraction;
  const UnitGuess unit = GuessUnit(ref.body_height);
  ref.centimetres_per_unit = unit.centimetres_per_unit;
  ref.unit = unit.name;
  ref.floor = ground;
  ref.floor_frame = ref.frame >= 0 ? ref.frame : first_standing_frame();
  if (ref.floor_frame >= 0) {
    std::vector<Transform> world;
    FrameWorld(skeleton, *motion, ref.floor_frame, &world);
    ref.floor = LowestFoot(CanonicalTransforms(map, world).data(), ref.up);
  }

  auto axis_name = [](const glm::dvec3& a) {
    static const char* kNames[] = {"X", "Y", "Z"};
    for (int i = 0; i < 3; ++i) {
      if (std::abs(a[i]) == 1.0) return std::string(a[i] > 0 ? "+" : "-") + kNames[i];
    }
    return absl::StrFormat("(%.3f, %.3f, %.3f)", a.x, a.y, a.z);
  };
  std::string from = ReferenceSourceName(ref.source);
  if (ref.frame >= 0) from += absl::StrFormat(" (frame %d)", ref.frame);
  if (options.pose != nullptr) from += " (a pose file's first frame)";
  if (turned_upright) from += " turned upright (it lies in the motion's world)";
  absl::StrAppend(&ref.description, from, "; up ", axis_name(ref.up), ", facing ",
                  axis_name(ref.forward), ", unit ", ref.unit);
  if (ref.doubtful) {
    absl::StrAppend(&ref.description,
                    "; DOUBTFUL: no standing pose found, the reference may not be the "
                    "performer's T-pose (name one with --source-reference-frame N)");
  }
  return ref;
}

ReferencePose StraightenedReference(const Skeleton& skeleton, const JointMap& map,
                                    const ReferencePose& reference, const std::string& why) {
  ReferencePose out = reference;
  if (reference.straightened) return out;
  Pose pose = ZeroPose(skeleton);
  pose.rotations = reference.local_rotations;
  pose = Straightener(skeleton, map, std::move(pose), reference.up, reference.forward).Run();
  out.local_rotations = pose.rotations;
  out.straightened = true;
  if (out.floor_frame < 0) {
    out.floor = LowestFoot(CanonicalTransforms(map, PoseWorld(skeleton, pose)).data(), out.up);
  }
  absl::StrAppend(&out.description, "; straightened ", why);
  return out;
}

}  // namespace retarget
