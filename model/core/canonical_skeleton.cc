#include "model/core/canonical_skeleton.h"

namespace retarget {

int CanonicalIndex(std::string_view name) {
  for (int i = 0; i < kCanonicalJointCount; ++i) {
    if (kCanonicalNames[i] == name) return i;
  }
  return -1;
}

bool IsCanonicalName(std::string_view name) { return CanonicalIndex(name) >= 0; }

std::string CanonicalNameList() {
  std::string list;
  for (std::string_view name : kCanonicalNames) {
    if (!list.empty()) list += ", ";
    list += std::string(name);
  }
  return list;
}

}  // namespace retarget
