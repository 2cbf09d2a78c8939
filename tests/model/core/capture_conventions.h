// The same motion on the same body written in the capture conventions that
// real files use (Z up, metres, inches, bones along X with their orients in the
// rotations, an A-pose rest, a lying zero pose, six channels on every joint, a
// ground-level root above the hips), for tests of the reference pose and of
// every way in (offline, clip, stream).
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <glm/gtc/constants.hpp>
#include <glm/gtc/quaternion.hpp>

#include "model/core/animation.h"
#include "model/core/procedural.h"
#include "model/core/rotation.h"

namespace retarget::testing {


// The procedural walk with a T-pose first frame (a capture's calibration
// pose), so a convention whose zero pose is not a T-pose finds the exact
// reference in the file.
inline Animation CalibratedWalk(const HumanoidProportions& body) {
  Animation a;
  a.skeleton = MakeHumanoid(body);
  Motion walk = *MakeProceduralMotion(a.skeleton, "walk", 40, 30.0);
  Motion out = RestMotion(a.skeleton, 1, 30.0);
  out.translations.insert(out.translations.end(), walk.translations.begin(),
                          walk.translations.end());
  out.rotations.insert(out.rotations.end(), walk.rotations.begin(), walk.rotations.end());
  a.motion = out;
  return a;
}

// Every joint's frame turned by orient[j] (world, in the T-pose): offsets and
// rotations change, world positions do not (a rig with joint orients baked in).
inline Animation Reorient(const Animation& in, const std::function<glm::dquat(int)>& orient) {
  Animation out = in;
  const Skeleton& s = in.skeleton;
  for (int j = 0; j < s.size(); ++j) {
    const int p = s.joints[j].parent;
    const glm::dquat op = p < 0 ? glm::dquat(1, 0, 0, 0) : orient(p);
    out.skeleton.joints[j].rest.translation = glm::inverse(op) * s.joints[j].rest.translation;
    if (s.joints[j].end_site) out.skeleton.joints[j].end_site = glm::inverse(orient(j)) * *s.joints[j].end_site;
    for (int f = 0; f < in.motion.frame_count(); ++f) {
      out.motion.rotation(f, j) = glm::normalize(glm::inverse(op) * in.motion.rotation(f, j) * orient(j));
      out.motion.translation(f, j) = glm::inverse(op) * in.motion.translation(f, j);
    }
  }
  return out;
}

// The whole world turned by `turn` and scaled by `scale` (another up axis,
// another unit): every offset and translation turned and scaled, every local
// rotation conjugated, so the zero pose stands along the turned up axis.
inline Animation World(const Animation& in, const glm::dquat& turn, double scale) {
  Animation out = in;
  for (Joint& joint : out.skeleton.joints) {
    joint.rest.translation = scale * (turn * joint.rest.translation);
    if (joint.end_site) joint.end_site = scale * (turn * *joint.end_site);
  }
  for (glm::dvec3& t : out.motion.translations) t = scale * (turn * t);
  for (glm::dquat& q : out.motion.rotations) q = glm::normalize(turn * q * glm::inverse(turn));
  return out;
}

struct Convention {
  std::string name;
  std::function<Animation(const Animation&)> make;
  // Maps the convention's world positions back into the original's.
  std::function<glm::dvec3(const glm::dvec3&)> to_original;
  // A joint's name in the original (conventions that rename joints).
  std::function<std::string(const std::string&)> original_name = [](const std::string& n) {
    return n;
  };
};

inline glm::dvec3 Same(const glm::dvec3& p) { return p; }

// A naming dialect no rule knows, reversible: "Knochen_" and the name's bytes
// in hex ("LeftUpLeg" -> "Knochen_4c6566745570...").
inline std::string UnknownName(const std::string& name) {
  static const char* const kHex = "0123456789abcdef";
  std::string out = "Knochen_";
  for (unsigned char c : name) {
    out.push_back(kHex[c >> 4]);
    out.push_back(kHex[c & 15]);
  }
  return out;
}
inline std::string KnownName(const std::string& unknown) {  // other names unchanged
  if (unknown.rfind("Knochen_", 0) != 0) return unknown;
  const std::string hex = unknown.substr(8);
  std::string out;
  for (size_t i = 0; i + 1 < hex.size(); i += 2) {
    out.push_back(static_cast<char>(std::stoi(hex.substr(i, 2), nullptr, 16)));
  }
  return out;
}
inline Animation Renamed(const Animation& a) {
  Animation out = a;
  for (Joint& joint : out.skeleton.joints) joint.name = UnknownName(joint.name);
  return out;
}

inline std::vector<Convention> Conventions() {
  const glm::dquat z_up = glm::angleAxis(glm::pi<double>() / 2, glm::dvec3(1, 0, 0));  // +Y -> +Z
  std::vector<Convention> c;
  c.push_back({"z_up", [=](const Animation& a) { return World(a, z_up, 1.0); },
               [=](const glm::dvec3& p) { return glm::inverse(z_up) * p; }});
  c.push_back({"metres", [](const Animation& a) { return World(a, glm::dquat(1, 0, 0, 0), 0.01); },
               [](const glm::dvec3& p) { return p / 0.01; }});
  c.push_back({"inches", [](const Animation& a) { return World(a, glm::dquat(1, 0, 0, 0), 1 / 2.54); },
               [](const glm::dvec3& p) { return p * 2.54; }});
  const auto bones_along_x = [](const Animation& a) {
    return Reorient(a, [&](int j) {
      // Each joint's local X along its bone to its first child.
      const std::vector<int> children = a.skeleton.Children(j);
      glm::dvec3 bone = children.empty() ? glm::dvec3(0, 1, 0)
                                         : a.skeleton.joints[children[0]].rest.translation;
      if (glm::length(bone) < 1e-9) bone = glm::dvec3(0, 1, 0);
      return SmallestRotation(glm::dvec3(1, 0, 0), glm::normalize(bone));
    });
  };
  c.push_back({"bones_along_x", bones_along_x, Same});
  // Names no rule knows: mapped by the skeleton's shape, in the rest pose or,
  // with bones along X, in the motion's first frame.
  c.push_back({"unknown_names", Renamed, Same, KnownName});
  c.push_back({"unknown_names_bones_along_x",
               [=](const Animation& a) { return Renamed(bones_along_x(a)); }, Same, KnownName});
  c.push_back({"a_pose_rest",
               [](const Animation& a) {
                 return Reorient(a, [&](int j) {
                   const std::string& n = a.skeleton.joints[j].name;
                   if (n == "LeftArm" || n == "LeftForeArm" || n == "LeftHand")
                     return glm::angleAxis(glm::pi<double>() / 4, glm::dvec3(0, 0, 1));
                   if (n == "RightArm" || n == "RightForeArm" || n == "RightHand")
                     return glm::angleAxis(-glm::pi<double>() / 4, glm::dvec3(0, 0, 1));
                   return glm::dquat(1, 0, 0, 0);
                 });
               },
               Same});
  c.push_back({"lying_zero_pose",
               [](const Animation& a) {
                 return Reorient(a, [](int) { return glm::angleAxis(-glm::pi<double>() / 2, glm::dvec3(1, 0, 0)); });
               },
               Same});
  c.push_back({"six_channels",
               [](const Animation& a) {
                 Animation out = a;
                 for (Joint& joint : out.skeleton.joints) {
                   joint.channels = {Channel::kXposition, Channel::kYposition, Channel::kZposition,
                                     Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
                 }
                 return out;
               },
               Same});
  c.push_back({"ground_root",
               [](const Animation& a) {
                 Animation out;
                 out.skeleton.joints.push_back(Joint{"joint_Root", -1, {}, a.skeleton.joints[0].channels, {}});
                 for (Joint joint : a.skeleton.joints) {
                   joint.parent += 1;
                   if (joint.parent == 0) joint.channels = {Channel::kXposition, Channel::kYposition,
                                                            Channel::kZposition, Channel::kZrotation,
                                                            Channel::kXrotation, Channel::kYrotation};
                   out.skeleton.joints.push_back(joint);
                 }
                 const int n = out.skeleton.size();
                 out.motion = RestMotion(out.skeleton, a.motion.frame_count(), a.motion.fps);
                 for (int f = 0; f < a.motion.frame_count(); ++f) {
                   const glm::dvec3 hips = a.motion.translation(f, 0);
                   out.motion.translation(f, 0) = glm::dvec3(hips.x, 0.0, hips.z);
                   out.motion.translation(f, 1) = glm::dvec3(0.0, hips.y, 0.0);
                   for (int j = 1; j < n; ++j) out.motion.rotation(f, j) = a.motion.rotation(f, j - 1);
                 }
                 return out;
               },
               Same});
  return c;
}

}  // namespace retarget::testing
