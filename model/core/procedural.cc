#include "model/core/procedural.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <initializer_list>
#include <utility>

#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kGravity = 981.0;  // cm/s^2

// abseil here may not take std::string_view in StrCat.
std::string Str(std::string_view s) { return std::string(s); }

double Rad(double degrees) { return degrees * kPi / 180.0; }

glm::dquat RotX(double radians) { return glm::angleAxis(radians, glm::dvec3(1, 0, 0)); }
glm::dquat RotY(double radians) { return glm::angleAxis(radians, glm::dvec3(0, 1, 0)); }
glm::dquat RotZ(double radians) { return glm::angleAxis(radians, glm::dvec3(0, 0, 1)); }

double Smooth(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}

// Smoothstep interpolation between (time, value) keys; constant outside.
double Keyframes(std::initializer_list<std::pair<double, double>> keys, double t) {
  const std::pair<double, double>* prev = nullptr;
  for (const auto& key : keys) {
    if (t < key.first) {
      if (prev == nullptr) return key.second;
      const double s = Smooth((t - prev->first) / (key.first - prev->first));
      return prev->second + (key.second - prev->second) * s;
    }
    prev = &key;
  }
  return prev == nullptr ? 0.0 : prev->second;
}

double Frac(double x) { return x - std::floor(x); }

// The shortest-arc rotation taking unit vector `from` onto unit vector `to`.
glm::dquat FromTo(const glm::dvec3& from, const glm::dvec3& to) {
  const double w = 1.0 + glm::dot(from, to);
  if (w < 1e-12) {
    glm::dvec3 axis = glm::cross(from, glm::dvec3(1, 0, 0));
    if (glm::length(axis) < 1e-6) axis = glm::cross(from, glm::dvec3(0, 0, 1));
    return glm::angleAxis(kPi, glm::normalize(axis));
  }
  const glm::dvec3 c = glm::cross(from, to);
  return glm::normalize(glm::dquat(w, c.x, c.y, c.z));
}

// ---------------------------------------------------------------------------
// Skeleton.

Joint MakeJoint(std::string_view name, int parent, const glm::dvec3& offset) {
  Joint joint;
  joint.name = std::string(name);
  joint.parent = parent;
  joint.rest.translation = offset;
  if (parent < 0) {
    joint.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                      Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
  } else {
    joint.channels = {Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
  }
  return joint;
}

// ---------------------------------------------------------------------------
// Motion.

// What the generator needs to know about the skeleton.
struct Rig {
  std::array<int, kCanonicalJointCount> index{};  // canonical -> skeleton joint
  glm::dvec3 root_rest{0.0};                      // Hips rest translation
  std::array<glm::dvec3, 2> hip_offset{};         // UpLeg rest translation, L/R
  std::array<glm::dvec3, 2> thigh{};              // Leg rest translation
  std::array<glm::dvec3, 2> shin{};               // Foot rest translation
  double floor = 0.0;                             // rest Y of the toes: the floor
  double ankle_height = 0.0;                      // rest ankle height above the floor
  double leg = 0.0;                               // rest hip-joint height above the floor
};

absl::StatusOr<Rig> MakeRig(const Skeleton& skeleton) {
  Rig rig;
  std::vector<std::string> problems;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int j = skeleton.Find(kCanonicalNames[c]);
    rig.index[c] = j;
    if (j < 0) {
      problems.push_back(absl::StrCat("no joint '", Str(kCanonicalNames[c]), "'"));
      continue;
    }
    const glm::dquat& q = skeleton.joints[j].rest.rotation;
    if (std::abs(std::abs(q.w) - 1.0) > 1e-9) {
      problems.push_back(absl::StrCat("'", Str(kCanonicalNames[c]), "' has a rest rotation"));
    }
  }
  if (problems.empty()) {
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      const int parent = skeleton.joints[rig.index[c]].parent;
      const int want = kCanonicalParents[c] < 0 ? -1 : rig.index[kCanonicalParents[c]];
      if (parent != want) {
        problems.push_back(
            absl::StrCat("'", Str(kCanonicalNames[c]), "' is not a child of '",
                         c == 0 ? "(none)" : Str(kCanonicalNames[kCanonicalParents[c]]), "'"));
      }
    }
  }
  if (!problems.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat("procedural motion needs a canonical humanoid (as MakeHumanoid makes): ",
                     absl::StrJoin(problems, "; ")));
  }
  const auto rest = RestWorld(skeleton);
  auto at = [&](int c) -> const Joint& { return skeleton.joints[rig.index[c]]; };
  rig.root_rest = at(kHips).rest.translation;
  const int up_leg[2] = {kLeftUpLeg, kRightUpLeg};
  for (int side = 0; side < 2; ++side) {
    rig.hip_offset[side] = at(up_leg[side]).rest.translation;
    rig.thigh[side] = at(up_leg[side] + 1).rest.translation;
    rig.shin[side] = at(up_leg[side] + 2).rest.translation;
  }
  rig.floor = std::min(rest[rig.index[kLeftToeBase]].translation.y,
                       rest[rig.index[kRightToeBase]].translation.y);
  rig.ankle_height = rest[rig.index[kLeftFoot]].translation.y - rig.floor;
  rig.leg = rest[rig.index[kLeftUpLeg]].translation.y - rig.floor;
  if (!(rig.leg > 0.0) || !(rig.ankle_height >= 0.0) || glm::length(rig.thigh[0]) <= 0.0 ||
      glm::length(rig.shin[0]) <= 0.0) {
    return absl::InvalidArgumentError(
        "procedural motion needs a Y-up humanoid standing with its hips above its feet");
  }
  return rig;
}

struct FootTarget {
  glm::dvec3 ankle{0.0};                    // world position of the Foot joint
  glm::dquat rotation{1.0, 0.0, 0.0, 0.0};  // world rotation of the Foot joint
};

// One frame before the legs are solved: canonical local rotations.
struct Pose {
  glm::dvec3 root{0.0};
  std::array<glm::dquat, kCanonicalJointCount> local;
  std::array<FootTarget, 2> feet;

  Pose() { local.fill(glm::dquat(1.0, 0.0, 0.0, 0.0)); }
};

// Two-bone IK: sets UpLeg, Leg and Foot local rotations so the ankle reaches
// the target (or points at it, leg straight, when out of reach) with the knee
// bending forward and the foot taking the target's world rotation.
void SolveLeg(const Rig& rig, int side, Pose* pose) {
  const int up_leg = side == 0 ? kLeftUpLeg : kRightUpLeg;
  const glm::dquat& root_rot = pose->local[kHips];
  const glm::dvec3 hip = pose->root + root_rot * rig.hip_offset[side];
  const glm::dvec3 d = glm::inverse(root_rot) * (pose->feet[side].ankle - hip);
  const double a = glm::length(rig.thigh[side]);
  const double b = glm::length(rig.shin[side]);
  const double dist = std::clamp(glm::length(d), std::abs(a - b) + 1e-9, a + b);
  const double cos_inner = std::clamp((a * a + b * b - dist * dist) / (2.0 * a * b), -1.0, 1.0);
  const double bend = kPi - std::acos(cos_inner);
  const glm::dquat knee = RotX(bend);
  const glm::dvec3 e = rig.thigh[side] + knee * rig.shin[side];
  glm::dquat hip_rot(1.0, 0.0, 0.0, 0.0);
  if (glm::length(d) > 1e-9 && glm::length(e) > 1e-9) {
    hip_rot = FromTo(glm::normalize(e), glm::normalize(d));
  }
  pose->local[up_leg] = hip_rot;
  pose->local[up_leg + 1] = knee;
  const glm::dquat shin_world = root_rot * hip_rot * knee;
  pose->local[up_leg + 2] = glm::normalize(glm::inverse(shin_world) * pose->feet[side].rotation);
}

// Stepping feet planned from a path: each foot is planted for `duty` of a
// cycle of `period` seconds where the path put its hip at mid-stance, and
// swings to the next plant, lifted by up to `lift`. `path(t, &pos, &yaw)` gives
// the body's horizontal position and heading.
struct Stepper {
  double period = 1.0;
  double duty = 0.6;
  double lift = 0.0;

  template <typename Path>
  FootTarget Foot(const Rig& rig, int side, double t, const Path& path) const {
    const double phase = side == 0 ? 0.0 : 0.5;
    const double cycles = t / period - phase;
    const double k = std::floor(cycles);
    const double u = cycles - k;
    auto plant = [&](double cycle, glm::dvec3* pos, double* yaw) {
      const double tm = (cycle + phase + 0.5 * duty) * period;
      glm::dvec3 body;
      path(tm, &body, yaw);
      glm::dvec3 lateral = rig.hip_offset[side];
      lateral.y = 0.0;
      lateral.z = 0.0;
      *pos = body + RotY(*yaw) * lateral;
    };
    glm::dvec3 pos;
    double yaw;
    plant(k, &pos, &yaw);
    double height = 0.0;
    if (u >= duty) {
      glm::dvec3 next_pos;
      double next_yaw;
      plant(k + 1.0, &next_pos, &next_yaw);
      const double s = (u - duty) / (1.0 - duty);
      const double blend = Smooth(s);
      pos = pos + (next_pos - pos) * blend;
      yaw = yaw + (next_yaw - yaw) * blend;
      height = lift * std::sin(kPi * s);
    }
    FootTarget target;
    target.ankle = glm::dvec3(pos.x, rig.floor + rig.ankle_height + height, pos.z);
    target.rotation = RotY(yaw);
    return target;
  }
};

// Arms hanging at the sides (abducted `down` radians below the T-pose).
void LowerArms(double down, Pose* pose) {
  pose->local[kLeftArm] = RotZ(-down);
  pose->local[kRightArm] = RotZ(down);
}

FootTarget StandingFoot(const Rig& rig, int side, const glm::dvec3& body) {
  FootTarget target;
  target.ankle = glm::dvec3(body.x + rig.hip_offset[side].x, rig.floor + rig.ankle_height,
                            body.z + rig.hip_offset[side].z);
  return target;
}

Pose Walk(const Rig& rig, double t) {
  const double leg = rig.leg;
  const double period = 1.1 * std::sqrt(leg / 88.0);
  const double stride = 0.9 * leg;  // two steps
  const double speed = stride / period;
  const double u = Frac(t / period);
  auto path = [&](double time, glm::dvec3* pos, double* yaw) {
    *pos = glm::dvec3(rig.root_rest.x, 0.0, rig.root_rest.z + speed * time);
    *yaw = 0.0;
  };
  Pose pose;
  glm::dvec3 body;
  double yaw;
  path(t, &body, &yaw);
  const double bob = 0.5 + 0.5 * std::cos(4.0 * kPi * (u - 0.05));
  pose.root = body + glm::dvec3(0.02 * leg * std::sin(2.0 * kPi * (u - 0.05)),
                                rig.root_rest.y - 0.03 * leg - 0.025 * leg * bob, 0.0);
  const double swing = std::cos(2.0 * kPi * u);  // +1: left leg forward
  pose.local[kHips] = RotY(Rad(-5.0) * swing) * RotX(Rad(3.0));
  for (int j : {kSpine, kSpine1, kSpine2}) pose.local[j] = RotY(Rad(3.0) * swing);
  pose.local[kNeck] = RotY(Rad(-4.0) * swing) * RotX(Rad(-2.0));
  LowerArms(Rad(72.0), &pose);
  pose.local[kLeftArm] = RotX(Rad(18.0) * swing) * pose.local[kLeftArm];
  pose.local[kRightArm] = RotX(Rad(-18.0) * swing) * pose.local[kRightArm];
  pose.local[kLeftForeArm] = RotY(-Rad(15.0 + 8.0 * (1.0 - swing)));
  pose.local[kRightForeArm] = RotY(Rad(15.0 + 8.0 * (1.0 + swing)));
  const Stepper stepper{period, 0.62, 0.09 * leg};
  for (int side = 0; side < 2; ++side) pose.feet[side] = stepper.Foot(rig, side, t, path);
  return pose;
}

Pose Turn(const Rig& rig, double t) {
  const double leg = rig.leg;
  const double rate = Rad(90.0);  // rad/s, turning left (counter-clockwise seen from above)
  const double period = 1.0 * std::sqrt(leg / 88.0);
  auto path = [&](double time, glm::dvec3* pos, double* yaw) {
    *pos = glm::dvec3(rig.root_rest.x, 0.0, rig.root_rest.z);
    *yaw = rate * time;
  };
  Pose pose;
  glm::dvec3 body;
  double yaw;
  path(t, &body, &yaw);
  const double bob = 0.5 + 0.5 * std::cos(4.0 * kPi * Frac(t / period));
  pose.root = body + glm::dvec3(0.0, rig.root_rest.y - 0.03 * leg - 0.01 * leg * bob, 0.0);
  pose.local[kHips] = RotY(yaw);
  pose.local[kSpine1] = RotY(Rad(4.0));  // the chest leads the turn
  LowerArms(Rad(70.0), &pose);
  pose.local[kLeftForeArm] = RotY(-Rad(15.0));
  pose.local[kRightForeArm] = RotY(Rad(15.0));
  const Stepper stepper{period, 0.6, 0.06 * leg};
  for (int side = 0; side < 2; ++side) pose.feet[side] = stepper.Foot(rig, side, t, path);
  return pose;
}

Pose Squat(const Rig& rig, double t) {
  const double leg = rig.leg;
  const double period = 3.0;
  const double s = 0.5 - 0.5 * std::cos(2.0 * kPi * t / period);  // 0 standing, 1 deepest
  Pose pose;
  const glm::dvec3 body(rig.root_rest.x, 0.0, rig.root_rest.z);
  pose.root =
      body + glm::dvec3(0.0, rig.root_rest.y - 0.01 * leg - 0.36 * leg * s, -0.12 * leg * s);
  pose.local[kHips] = RotX(Rad(25.0) * s);
  for (int j : {kSpine, kSpine1, kSpine2}) pose.local[j] = RotX(Rad(4.0) * s);
  pose.local[kNeck] = RotX(Rad(-15.0) * s);
  pose.local[kHead] = RotX(Rad(-10.0) * s);
  // Arms from hanging to reaching forward (and tilted up against the lean).
  pose.local[kLeftArm] = glm::slerp(RotZ(Rad(-70.0)), RotX(Rad(-30.0)) * RotY(Rad(-85.0)), s);
  pose.local[kRightArm] = glm::slerp(RotZ(Rad(70.0)), RotX(Rad(-30.0)) * RotY(Rad(85.0)), s);
  for (int side = 0; side < 2; ++side) pose.feet[side] = StandingFoot(rig, side, body);
  return pose;
}

Pose Wave(const Rig& rig, double t) {
  const double leg = rig.leg;
  Pose pose;
  const glm::dvec3 body(rig.root_rest.x, 0.0, rig.root_rest.z);
  pose.root = body + glm::dvec3(0.012 * leg * std::sin(2.0 * kPi * t / 4.0),
                                rig.root_rest.y - 0.01 * leg, 0.0);
  pose.local[kHips] = RotZ(Rad(1.5) * std::sin(2.0 * kPi * t / 4.0));
  pose.local[kSpine1] = RotX(Rad(1.0) * std::sin(2.0 * kPi * t / 4.0));  // breathing
  pose.local[kSpine2] = RotZ(Rad(3.0));  // lean a little away from the waving arm
  pose.local[kLeftArm] = RotZ(Rad(-72.0));
  pose.local[kLeftForeArm] = RotY(-Rad(10.0));
  const double wave = std::sin(2.0 * kPi * t / 0.8);
  pose.local[kRightShoulder] = RotZ(Rad(-10.0));
  pose.local[kRightArm] = RotY(Rad(20.0)) * RotZ(Rad(-55.0));
  pose.local[kRightForeArm] = RotZ(Rad(-35.0 - 25.0 * wave));
  pose.local[kRightHand] = RotZ(Rad(-10.0 * wave));
  for (int side = 0; side < 2; ++side) pose.feet[side] = StandingFoot(rig, side, body);
  return pose;
}

Pose Jump(const Rig& rig, double t) {
  const double leg = rig.leg;
  const double bent = 0.02 * leg;    // the knees never lock
  const double crouch = 0.22 * leg;  // depth of the crouch below standing
  const double apex = 0.25 * leg;    // hips' rise above standing height at the top
  const double flight = 2.0 * std::sqrt(2.0 * (apex + bent) / kGravity);
  const double period = std::max(2.2, 0.8 + flight + 0.95);
  const double land = 0.8 + flight;
  const double tau = Frac(t / period) * period;
  double r = -bent;   // hips' height relative to standing
  double load = 0.0;  // 0 standing .. 1 deepest crouch, for the legs and lean
  if (tau >= 0.2 && tau < 0.6) {
    load = Smooth((tau - 0.2) / 0.4);
  } else if (tau >= 0.6 && tau < 0.8) {
    load = 1.0 - Smooth((tau - 0.6) / 0.2);
  } else if (tau >= 0.8 && tau < land) {
    const double x = tau - 0.8;
    const double v0 = 0.5 * kGravity * flight;
    r = -bent + v0 * x - 0.5 * kGravity * x * x;
  } else if (tau >= land && tau < land + 0.35) {
    load = 0.7 * std::sin(0.5 * kPi * (tau - land) / 0.35);
  } else if (tau >= land + 0.35 && tau < land + 0.85) {
    load = 0.7 * (1.0 - Smooth((tau - land - 0.35) / 0.5));
  }
  // Arm swing about X (+ = backward): back while crouching, forward and up
  // through the take-off, down again after landing.
  const double arms = Rad(Keyframes({{0.2, 0.0},
                                     {0.6, 40.0},
                                     {0.8 + 0.6 * flight, -90.0},
                                     {land + 0.35, 10.0},
                                     {land + 0.85, 0.0}},
                                    tau));
  if (tau < 0.8 || tau >= land) r = -bent - (crouch - bent) * load;
  Pose pose;
  const glm::dvec3 body(rig.root_rest.x, 0.0, rig.root_rest.z);
  pose.root = body + glm::dvec3(0.0, rig.root_rest.y + r, -0.08 * leg * load);
  pose.local[kHips] = RotX(Rad(30.0) * load);
  pose.local[kSpine1] = RotX(Rad(5.0) * load);
  pose.local[kNeck] = RotX(Rad(-20.0) * load);
  LowerArms(Rad(75.0), &pose);
  pose.local[kLeftArm] = RotX(arms) * pose.local[kLeftArm];
  pose.local[kRightArm] = RotX(arms) * pose.local[kRightArm];
  const double lift = std::max(0.0, r + bent);
  for (int side = 0; side < 2; ++side) {
    pose.feet[side] = StandingFoot(rig, side, body);
    pose.feet[side].ankle.y += lift;
    pose.feet[side].rotation = RotX(Rad(20.0) * std::min(1.0, lift / (0.5 * apex)));
  }
  return pose;
}

using PoseFn = Pose (*)(const Rig&, double);

struct Kind {
  std::string_view name;
  PoseFn fn;
};

constexpr Kind kKinds[] = {
    {"walk", Walk}, {"squat", Squat}, {"wave", Wave}, {"jump", Jump}, {"turn", Turn}};

}  // namespace

std::vector<std::string> HumanoidPresetNames() {
  return {"average", "tall", "short_legs", "long_arms", "child"};
}

absl::StatusOr<HumanoidProportions> HumanoidPreset(std::string_view name) {
  HumanoidProportions p;
  if (name == "average") return p;
  if (name == "tall") {
    p.scale = 1.12;
    return p;
  }
  if (name == "short_legs") {
    p.leg_length = 72.0;
    p.torso_length = 54.0;
    p.arm_length = 54.0;
    p.hip_width = 20.0;
    p.foot_length = 22.0;
    return p;
  }
  if (name == "long_arms") {
    p.arm_length = 68.0;
    p.hand_length = 20.0;
    p.shoulder_width = 40.0;
    return p;
  }
  if (name == "child") {
    p.leg_length = 55.0;
    p.pelvis_height = 4.0;
    p.torso_length = 36.0;
    p.neck_length = 6.0;
    p.head_length = 20.0;
    p.arm_length = 40.0;
    p.hand_length = 12.0;
    p.hip_width = 13.0;
    p.shoulder_width = 26.0;
    p.foot_length = 17.0;
    return p;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("unknown humanoid preset '", Str(name),
                   "'; presets: ", absl::StrJoin(HumanoidPresetNames(), ", ")));
}

Skeleton MakeHumanoid(const HumanoidProportions& proportions) {
  const HumanoidProportions& p = proportions;
  const double k = p.scale;
  const double ankle = 0.09 * p.leg_length;
  const double thigh = 0.52 * (p.leg_length - ankle);
  const double shin = p.leg_length - ankle - thigh;
  const double ball = 0.65 * p.foot_length;  // ankle to the toe joint along +Z
  const double neck_base = 0.44 * p.torso_length;
  const double clavicle_in = 0.06 * p.shoulder_width;
  const double upper_arm = 0.53 * p.arm_length;
  const double forearm = p.arm_length - upper_arm;

  Skeleton s;
  std::vector<Joint>& j = s.joints;
  j.reserve(kCanonicalJointCount);
  auto add = [&](CanonicalJoint c, glm::dvec3 offset) {
    j.push_back(MakeJoint(kCanonicalNames[c], kCanonicalParents[c], k * offset));
  };
  add(kHips, {0.0, p.leg_length + p.pelvis_height, 0.0});
  add(kSpine, {0.0, 0.12 * p.torso_length, 0.0});
  add(kSpine1, {0.0, 0.22 * p.torso_length, 0.0});
  add(kSpine2, {0.0, 0.22 * p.torso_length, 0.0});
  add(kNeck, {0.0, neck_base, 0.0});
  add(kHead, {0.0, p.neck_length, 0.0});
  for (int side = 0; side < 2; ++side) {
    const double x = side == 0 ? 1.0 : -1.0;
    const CanonicalJoint up_leg = side == 0 ? kLeftUpLeg : kRightUpLeg;
    add(up_leg, {x * 0.5 * p.hip_width, -p.pelvis_height, 0.0});
    add(static_cast<CanonicalJoint>(up_leg + 1), {0.0, -thigh, 0.0});
    add(static_cast<CanonicalJoint>(up_leg + 2), {0.0, -shin, 0.0});
    add(static_cast<CanonicalJoint>(up_leg + 3), {0.0, -ankle, ball});
    j.back().end_site = k * glm::dvec3(0.0, 0.0, p.foot_length - ball);
  }
  for (int side = 0; side < 2; ++side) {
    const double x = side == 0 ? 1.0 : -1.0;
    const CanonicalJoint shoulder = side == 0 ? kLeftShoulder : kRightShoulder;
    add(shoulder, {x * clavicle_in, 0.75 * neck_base, 0.0});
    add(static_cast<CanonicalJoint>(shoulder + 1),
        {x * (0.5 * p.shoulder_width - clavicle_in), 0.0, 0.0});
    add(static_cast<CanonicalJoint>(shoulder + 2), {x * upper_arm, 0.0, 0.0});
    add(static_cast<CanonicalJoint>(shoulder + 3), {x * forearm, 0.0, 0.0});
    j.back().end_site = k * glm::dvec3(x * p.hand_length, 0.0, 0.0);
  }
  // Head's End Site: the crown.
  j[kHead].end_site = k * glm::dvec3(0.0, p.head_length, 0.0);
  return s;
}

std::vector<std::string> ProceduralMotionKinds() {
  std::vector<std::string> names;
  for (const Kind& kind : kKinds) names.emplace_back(kind.name);
  return names;
}

absl::StatusOr<Motion> MakeProceduralMotion(const Skeleton& skeleton, std::string_view kind,
                                            int frame_count, double fps) {
  PoseFn fn = nullptr;
  for (const Kind& k : kKinds) {
    if (k.name == kind) fn = k.fn;
  }
  if (fn == nullptr) {
    return absl::InvalidArgumentError(
        absl::StrCat("unknown procedural motion kind '", Str(kind),
                     "'; kinds: ", absl::StrJoin(ProceduralMotionKinds(), ", ")));
  }
  if (frame_count < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("procedural motion needs at least 1 frame, got ", frame_count));
  }
  if (!(fps > 0.0) || !std::isfinite(fps)) {
    return absl::InvalidArgumentError(
        absl::StrCat("procedural motion fps ", fps, " is not positive"));
  }
  ASSIGN_OR_RETURN(const Rig rig, MakeRig(skeleton));
  Motion motion = RestMotion(skeleton, frame_count, fps);
  for (int f = 0; f < frame_count; ++f) {
    Pose pose = fn(rig, f / fps);
    SolveLeg(rig, 0, &pose);
    SolveLeg(rig, 1, &pose);
    motion.translation(f, rig.index[kHips]) = pose.root;
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      motion.rotation(f, rig.index[c]) = glm::normalize(pose.local[c]);
    }
  }
  return motion;
}

absl::StatusOr<Animation> MakeProceduralAnimation(std::string_view preset, std::string_view kind,
                                                  int frame_count, double fps) {
  ASSIGN_OR_RETURN(const HumanoidProportions proportions, HumanoidPreset(preset));
  Animation animation;
  animation.skeleton = MakeHumanoid(proportions);
  ASSIGN_OR_RETURN(animation.motion,
                   MakeProceduralMotion(animation.skeleton, kind, frame_count, fps));
  animation.source = absl::StrCat("procedural:", Str(preset), ":", Str(kind));
  return animation;
}

}  // namespace retarget
