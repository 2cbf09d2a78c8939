#include "model/core/canonical_skeleton.h"

namespace retarget {

int CanonicalIndex(std::string_view name) {
  for (int i = 0; i < kCanonicalJointCount; ++i) {
    if (kCanonicalNames[i] == name) return i;
  }
  return -1;
}

}  // namespace retarget
