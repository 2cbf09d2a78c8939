// A joint hierarchy with its rest pose and, for BVH, its channel layout.
#pragma once

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "model/core/transform.h"

namespace retarget {

// One animated value of a BVH joint, in file order.
enum class Channel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

std::string_view ChannelName(Channel channel);

struct Joint {
  std::string name;
  int parent = -1;  // index into Skeleton::joints; -1 for a root
  // Rest local transform relative to the parent. BVH: translation = OFFSET,
  // rotation identity. glTF: the node's rest TRS (rotations are not identity).
  Transform rest;
  // BVH channel layout in file order; empty for formats without channels.
  std::vector<Channel> channels;
  // BVH "End Site" offset below this joint, if the file has one.
  std::optional<glm::dvec3> end_site;
};

struct Skeleton {
  // Parents always come before their children (index order is a valid FK order).
  std::vector<Joint> joints;
  // Transform of the space the root joints live in (glTF: the world transform of
  // the skin's parent nodes, e.g. an armature that turns Z-up into Y-up or scales
  // centimetres to metres). Identity for BVH.
  Transform root_parent;

  int size() const { return static_cast<int>(joints.size()); }
  // Index of the joint called `name`, or -1.
  int Find(std::string_view name) const;
  // Indices of the direct children of `joint`.
  std::vector<int> Children(int joint) const;

  // Checks names are unique and non-empty, parents precede children, values are
  // finite. InvalidArgument naming the joint otherwise.
  absl::Status Validate() const;
};

// The joint name without any "namespace:" prefix ("newVegas:Hips" -> "Hips").
std::string_view StripNamespace(std::string_view name);

}  // namespace retarget
