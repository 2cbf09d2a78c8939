// The paired Mixamo-style dataset: <root>/<Character>/<Motion>.bvh, the same
// motion name on two characters being the same motion retargeted onto both.
// Loads clips into memory (canonical world transforms, features x, skeleton s),
// pairs them across characters and cuts training/test windows.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/features.h"
#include "model/core/transform.h"

namespace retarget {

struct DatasetSpec {
  std::string root;                          // e.g. build/data/mixamo
  std::vector<std::string> characters;       // folder names under root, in order
  std::vector<std::string> motions;          // motion names (file stems); empty = all
  std::vector<std::string> exclude_motions;  // dropped after `motions` is applied
  double fps = 0.0;                          // 0 = each file's native rate
  int train_window = 60;
  int train_stride = 30;
  int test_window = 120;
  // Facing filter time constant (FeatureOptions); fps comes from each clip.
  double facing_time_constant_s = FeatureOptions().facing_time_constant_s;
};

struct Clip {
  std::string character;
  std::string motion;
  std::string path;
  double fps = 0.0;  // after resampling
  int frame_count = 0;
  // Frame-major, f * 22 + c, as CanonicalWorldTransforms gives (in memory only).
  std::vector<Transform> canonical_world;
  std::array<Transform, kCanonicalJointCount> canonical_rest;
  ClipFeatures features;  // x over all frames, s
};

// Two clips of the same motion on two characters with equal frame counts;
// `a` belongs to the character listed first in the spec.
struct ClipPair {
  int a = -1;
  int b = -1;
};

struct Dataset {
  DatasetSpec spec;
  std::vector<Clip> clips;  // character-major in spec order, motions sorted by name
  std::vector<ClipPair> pairs;
  // Non-fatal findings (pairs skipped for unequal lengths, ...), one per line.
  std::vector<std::string> warnings;

  // Index of the clip, or -1.
  int Find(const std::string& character, const std::string& motion) const;
};

// Reads spec.characters' folders. Errors name the path: NotFound for a missing
// root or character folder, a requested motion missing on a character, or a
// character with no clips left after filtering; a file that fails to read or
// map passes on its error, prefixed with the path. InvalidArgument for an empty
// character list or bad window sizes.
absl::StatusOr<Dataset> LoadDataset(const DatasetSpec& spec);

// Motion names (file stems of *.bvh, sorted) in <root>/<character>.
absl::StatusOr<std::vector<std::string>> ListMotions(const std::string& root,
                                                     const std::string& character);
// One motion name per line; blank lines and lines starting with '#' are
// skipped, surrounding whitespace and a trailing ".bvh" removed. NotFound
// naming the path when it cannot be opened.
absl::StatusOr<std::vector<std::string>> ReadMotionList(const std::string& path);
// ReadMotionList(<root>/validation_motions.txt).
absl::StatusOr<std::vector<std::string>> ReadValidationMotions(const std::string& root);

// A frame range [start, start + length) of one clip.
struct WindowRange {
  int start = 0;
  int length = 0;
};
// Training windows: starts 0, stride, 2 stride, ... while the window fits, plus
// a tail window [n - window, n) when the strided ones miss the last frames. A
// clip shorter than `window` gives no training window.
std::vector<WindowRange> TrainingWindowRanges(int frame_count, int window, int stride);
// Test windows (the scoring rule): [0, w), [w, 2w), ... and, if frames remain,
// one last [n - w, n); a clip of w frames or fewer is one window [0, n).
std::vector<WindowRange> TestWindowRanges(int frame_count, int window);

struct ClipWindow {
  int clip = -1;
  WindowRange range;
};
// Windows of every clip (spec.train_window / train_stride, spec.test_window).
// For a pair, the ranges of its two clips are the same (equal frame counts).
std::vector<ClipWindow> TrainingWindows(const Dataset& dataset);
std::vector<ClipWindow> TestWindows(const Dataset& dataset);

}  // namespace retarget
