// A rigid transform with per-axis scale, composed as T * R * S (glTF order).
#pragma once

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

namespace retarget {

struct Transform {
  glm::dvec3 translation{0.0};
  glm::dquat rotation{1.0, 0.0, 0.0, 0.0};  // w, x, y, z
  glm::dvec3 scale{1.0};

  // Maps a point from this transform's local space into its parent's space.
  glm::dvec3 Apply(const glm::dvec3& point) const {
    return translation + rotation * (scale * point);
  }
};

// parent * child: the child's local transform expressed in the parent's parent
// space. Exact for uniform parent scale; with non-uniform parent scale the
// rotation part is approximated (glTF allows it, humanoid rigs do not use it).
inline Transform Compose(const Transform& parent, const Transform& child) {
  Transform out;
  out.translation = parent.Apply(child.translation);
  out.rotation = parent.rotation * child.rotation;
  out.scale = parent.scale * child.scale;
  return out;
}

}  // namespace retarget
