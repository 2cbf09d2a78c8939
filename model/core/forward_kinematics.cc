#include "model/core/forward_kinematics.h"

namespace retarget {

std::vector<Transform> RestWorld(const Skeleton& skeleton) {
  std::vector<Transform> world(skeleton.joints.size());
  for (int j = 0; j < skeleton.size(); ++j) {
    const Joint& joint = skeleton.joints[j];
    const Transform& parent = joint.parent < 0 ? skeleton.root_parent : world[joint.parent];
    world[j] = Compose(parent, joint.rest);
  }
  return world;
}

void FrameWorld(const Skeleton& skeleton, const Motion& motion, int frame,
                std::vector<Transform>* out) {
  out->resize(skeleton.joints.size());
  for (int j = 0; j < skeleton.size(); ++j) {
    const int parent = skeleton.joints[j].parent;
    const Transform& parent_world = parent < 0 ? skeleton.root_parent : (*out)[parent];
    (*out)[j] = Compose(parent_world, motion.Local(skeleton, frame, j));
  }
}

std::vector<glm::dvec3> WorldPositions(const Skeleton& skeleton, const Motion& motion) {
  std::vector<glm::dvec3> positions;
  positions.reserve(static_cast<size_t>(motion.frame_count()) * skeleton.size());
  std::vector<Transform> world;
  for (int f = 0; f < motion.frame_count(); ++f) {
    FrameWorld(skeleton, motion, f, &world);
    for (const Transform& t : world) positions.push_back(t.translation);
  }
  return positions;
}

}  // namespace retarget
