// Canonical clips of procedural humanoids for the metrics tests.
#pragma once

#include <algorithm>
#include <vector>

#include "model/core/animation.h"
#include "model/core/forward_kinematics.h"
#include "model/core/metrics.h"

namespace retarget::testing {

// The procedural humanoid's joints are the canonical ones in canonical order,
// so its FK world transforms are its canonical transforms.
inline CanonicalClip ProceduralClipOf(const Animation& animation) {
  CanonicalClip clip;
  std::vector<Transform> frame;
  for (int f = 0; f < animation.motion.frame_count(); ++f) {
    FrameWorld(animation.skeleton, animation.motion, f, &frame);
    clip.world.insert(clip.world.end(), frame.begin(), frame.end());
  }
  const auto rest = RestWorld(animation.skeleton);
  std::copy(rest.begin(), rest.end(), clip.rest.begin());
  return clip;
}

}  // namespace retarget::testing
