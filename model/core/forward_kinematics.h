// Forward kinematics on the CPU: local joint transforms to world transforms.
#pragma once

#include <vector>

#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

// World transforms of every joint in the rest pose (root_parent included).
std::vector<Transform> RestWorld(const Skeleton& skeleton);

// World transforms of every joint at one frame. `out` is resized.
void FrameWorld(const Skeleton& skeleton, const Motion& motion, int frame,
                std::vector<Transform>* out);

// World positions of every joint at every frame, frame-major.
std::vector<glm::dvec3> WorldPositions(const Skeleton& skeleton, const Motion& motion);

}  // namespace retarget
