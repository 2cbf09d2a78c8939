#include "model/core/skeleton.h"

#include <cmath>
#include <string_view>

#include "absl/container/flat_hash_set.h"
#include "absl/strings/str_format.h"

namespace retarget {
namespace {

bool Finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}
bool Finite(const glm::dquat& q) {
  return std::isfinite(q.w) && std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z);
}

}  // namespace

std::string_view ChannelName(Channel channel) {
  switch (channel) {
    case Channel::kXposition:
      return "Xposition";
    case Channel::kYposition:
      return "Yposition";
    case Channel::kZposition:
      return "Zposition";
    case Channel::kXrotation:
      return "Xrotation";
    case Channel::kYrotation:
      return "Yrotation";
    case Channel::kZrotation:
      return "Zrotation";
  }
  return "?";
}

int Skeleton::Find(std::string_view name) const {
  for (int i = 0; i < size(); ++i) {
    if (joints[i].name == name) return i;
  }
  return -1;
}

std::vector<int> Skeleton::Children(int joint) const {
  std::vector<int> out;
  for (int i = 0; i < size(); ++i) {
    if (joints[i].parent == joint) out.push_back(i);
  }
  return out;
}

absl::Status Skeleton::Validate() const {
  if (joints.empty()) return absl::InvalidArgumentError("skeleton has no joints");
  // Hashed: joint names share long prefixes ("mixamorig:"), which a sorted
  // set compares again on every insert (a session open validates each skeleton).
  absl::flat_hash_set<std::string_view> names;
  names.reserve(joints.size());
  for (int i = 0; i < size(); ++i) {
    const Joint& joint = joints[i];
    if (joint.name.empty()) {
      return absl::InvalidArgumentError(absl::StrFormat("joint %d has an empty name", i));
    }
    if (!names.insert(joint.name).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint name '%s' appears more than once", joint.name));
    }
    if (joint.parent < -1 || joint.parent >= i) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint '%s' has parent index %d; parents must precede children",
                          joint.name, joint.parent));
    }
    if (!Finite(joint.rest.translation) || !Finite(joint.rest.rotation) ||
        !Finite(joint.rest.scale) || (joint.end_site && !Finite(*joint.end_site))) {
      return absl::InvalidArgumentError(
          absl::StrFormat("joint '%s' has a non-finite rest value", joint.name));
    }
  }
  return absl::OkStatus();
}

std::string_view StripNamespace(std::string_view name) {
  const size_t colon = name.rfind(':');
  return colon == std::string_view::npos ? name : name.substr(colon + 1);
}

}  // namespace retarget
