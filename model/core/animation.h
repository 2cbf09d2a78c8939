// A skeleton with one motion on it: what a motion file holds once read.
#pragma once

#include <string>

#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

struct Animation {
  Skeleton skeleton;
  Motion motion;
  // Where it came from (a file name, "procedural:walk"), for messages.
  std::string source;
};

}  // namespace retarget
