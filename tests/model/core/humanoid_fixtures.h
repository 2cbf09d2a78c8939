// Hand-built humanoid skeletons and motions for mapping and copy tests.
#pragma once

#include <algorithm>
#include <random>
#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>

#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget::testing {

struct JointSpec {
  std::string name;
  std::string parent;  // "" for the root
  glm::dvec3 offset;   // rest offset from the parent, in world axes
};

// A skeleton from specs (parents listed first). With `random_rest_rotations`
// every joint gets a random rest rotation and its translation is expressed in
// the rotated parent frame, so world rest positions stay the same (glTF-like).
inline Skeleton BuildSkeleton(const std::vector<JointSpec>& specs, const std::string& prefix = "",
                              bool random_rest_rotations = false, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Skeleton s;
  std::vector<glm::dquat> world_rotation;
  for (const JointSpec& spec : specs) {
    Joint joint;
    joint.name = prefix + spec.name;
    joint.parent = spec.parent.empty() ? -1 : s.Find(prefix + spec.parent);
    glm::dquat q(1, 0, 0, 0);
    if (random_rest_rotations) {
      q = glm::normalize(glm::dquat(normal(rng), normal(rng), normal(rng), normal(rng)));
    }
    const glm::dquat parent_q =
        joint.parent < 0 ? glm::dquat(1, 0, 0, 0) : world_rotation[joint.parent];
    joint.rest.rotation = glm::inverse(parent_q) * q;
    joint.rest.translation = glm::inverse(parent_q) * spec.offset;
    world_rotation.push_back(q);
    s.joints.push_back(joint);
  }
  return s;
}

// A Mixamo-like humanoid (hips 100 above the ground), optionally with a
// `Pelvis` between Hips and the legs, finger and `_split` extras.
inline std::vector<JointSpec> MixamoSpecs(bool pelvis = false, double scale = 1.0) {
  const double k = scale;
  const std::string leg_parent = pelvis ? "Pelvis" : "Hips";
  std::vector<JointSpec> specs = {{"Hips", "", {0, 100 * k, 0}}};
  if (pelvis) specs.push_back({"Pelvis", "Hips", {0, -2 * k, 0}});
  const std::vector<JointSpec> rest = {
      {"Spine", "Hips", {0, 10 * k, 0}},
      {"Spine1", "Spine", {0, 10 * k, 1 * k}},
      {"Spine1_split", "Spine1", {0, 5 * k, 0}},
      {"Spine2", "Spine1_split", {0, 5 * k, 0}},
      {"Neck", "Spine2", {0, 15 * k, 0}},
      {"Head", "Neck", {0, 10 * k, 2 * k}},
      {"HeadTop_End", "Head", {0, 15 * k, 0}},
      {"LeftShoulder", "Spine2", {5 * k, 10 * k, 0}},
      {"LeftArm", "LeftShoulder", {10 * k, 0, 0}},
      {"LeftForeArm", "LeftArm", {25 * k, 0, -1 * k}},
      {"LeftHand", "LeftForeArm", {25 * k, 0, 0}},
      {"LeftHandIndex1", "LeftHand", {8 * k, 0, 2 * k}},
      {"RightShoulder", "Spine2", {-5 * k, 10 * k, 0}},
      {"RightArm", "RightShoulder", {-10 * k, 0, 0}},
      {"RightForeArm", "RightArm", {-25 * k, 0, -1 * k}},
      {"RightHand", "RightForeArm", {-25 * k, 0, 0}},
      {"RightHandIndex1", "RightHand", {-8 * k, 0, 2 * k}},
      {"LeftUpLeg", leg_parent, {10 * k, -5 * k, 0}},
      {"LeftLeg", "LeftUpLeg", {0, -45 * k, 1 * k}},
      {"LeftFoot", "LeftLeg", {0, -42 * k, -1 * k}},
      {"LeftToeBase", "LeftFoot", {0, -6 * k, 12 * k}},
      {"RightUpLeg", leg_parent, {-10 * k, -5 * k, 0}},
      {"RightLeg", "RightUpLeg", {0, -45 * k, 1 * k}},
      {"RightFoot", "RightLeg", {0, -42 * k, -1 * k}},
      {"RightToeBase", "RightFoot", {0, -6 * k, 12 * k}},
  };
  specs.insert(specs.end(), rest.begin(), rest.end());
  if (pelvis) {
    for (JointSpec& spec : specs) {
      if (spec.name == "LeftUpLeg" || spec.name == "RightUpLeg") spec.offset.y += 2 * k;
    }
  }
  return specs;
}

// A random motion: every joint whose name is in `animated` (all when empty)
// gets a random rotation on top of its rest rotation; the root moves.
inline Motion RandomMotion(const Skeleton& s, int frames, const std::vector<int>& animated,
                           unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> normal;
  Motion m = RestMotion(s, frames, 30.0);
  for (int f = 0; f < frames; ++f) {
    for (int j = 0; j < s.size(); ++j) {
      const bool animate =
          animated.empty() || std::find(animated.begin(), animated.end(), j) != animated.end();
      if (!animate) continue;
      const glm::dvec3 axis = glm::normalize(glm::dvec3(normal(rng), normal(rng), normal(rng)));
      m.rotation(f, j) = s.joints[j].rest.rotation * glm::angleAxis(0.6 * normal(rng), axis);
    }
    m.translation(f, 0) += glm::dvec3(30 * normal(rng), 5 * normal(rng), 30 * normal(rng));
  }
  return m;
}

}  // namespace retarget::testing
