// The joint-weight mask M of the paper (method.md, "The paper's contribution").
//
// For the set J_E of joints weighted n times and the rest J_N (J = |J_E| + |J_N|
// = 22 canonical joints):
//   M_j = n J / (n |J_E| + |J_N|)   for j in J_E
//   M_j =   J / (n |J_E| + |J_N|)   otherwise,
// so that the 22 weights sum to J. n = 1 (or an empty J_E) gives all ones. The
// losses (model/nn/losses.h) compare M∘p: each joint's weight multiplies all three
// of its coordinates, in every frame.
#pragma once

#include <string>
#include <vector>

#include <torch/torch.h>

#include "absl/status/status.h"

namespace retarget {

struct JointWeightConfig {
  // How many times more the joints of J_E count. 1 = no weighting; the paper
  // found 2 best (4 and 8 worse than none).
  double n = 2.0;
  // Canonical joint names (model/core/canonical_skeleton.h) forming J_E: limb
  // ends, the head and the root. Duplicates count once.
  std::vector<std::string> weighted_joints = {"Hips",      "Head",        "LeftHand",
                                              "RightHand", "LeftToeBase", "RightToeBase"};

  // InvalidArgument for n < 1 or non-finite, or a name that is not a canonical
  // joint (the message names it).
  absl::Status Validate() const;
};

// The mask M as a float tensor of shape (22), indexed by canonical joint. Call
// Validate() first: an invalid config throws std::invalid_argument.
torch::Tensor JointWeightMask(const JointWeightConfig& config);

}  // namespace retarget
