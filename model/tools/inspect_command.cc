#include <cstdio>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/core/forward_kinematics.h"
#include "model/core/body_ratios.h"
#include "model/core/conformed_skeleton.h"
#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/motion_io.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"
#include "model/tools/commands.h"

namespace retarget {
namespace {

std::string ChannelList(const Joint& joint) {
  std::vector<std::string> names;
  for (Channel c : joint.channels) names.emplace_back(ChannelName(c));
  return absl::StrJoin(names, " ");
}

void PrintGltfContents(const std::string& path) {
  absl::StatusOr<GltfContents> contents = ListGltf(path);
  if (!contents.ok()) return;
  std::printf("skins:\n");
  for (size_t i = 0; i < contents->skins.size(); ++i) {
    std::printf("  [%zu] %s (%d joints)\n", i, contents->skins[i].name.c_str(),
                contents->skins[i].joint_count);
  }
  std::printf("animations:\n");
  for (size_t i = 0; i < contents->animations.size(); ++i) {
    std::printf("  [%zu] %s (%.3f s)\n", i, contents->animations[i].name.c_str(),
                contents->animations[i].duration_seconds);
  }
}

}  // namespace

// World position of every joint at every frame (forward kinematics, the
// file's units), so scripts need no reader of their own: CSV rows
// "frame,joint,x,y,z" after a header, or one JSON object {"fps", "joints":
// [names], "frames": [[[x, y, z] per joint] per frame]}.
namespace {

absl::Status PrintPositions(const Animation& animation, const std::string& format) {
  if (format != "csv" && format != "json") {
    return absl::InvalidArgumentError(
        absl::StrFormat("--positions expects csv or json, got '%s'", format));
  }
  const std::vector<glm::dvec3> positions = WorldPositions(animation.skeleton, animation.motion);
  const int joints = animation.skeleton.size();
  const int frames = animation.motion.frame_count();
  if (format == "csv") {
    std::printf("frame,joint,x,y,z\n");
    for (int f = 0; f < frames; ++f) {
      for (int j = 0; j < joints; ++j) {
        const glm::dvec3& p = positions[static_cast<size_t>(f) * joints + j];
        std::printf("%d,%s,%.9g,%.9g,%.9g\n", f, animation.skeleton.joints[j].name.c_str(), p.x,
                    p.y, p.z);
      }
    }
    return absl::OkStatus();
  }
  nlohmann::json out = {{"fps", animation.motion.fps}, {"joints", nlohmann::json::array()},
                        {"frames", nlohmann::json::array()}};
  for (const Joint& joint : animation.skeleton.joints) out["joints"].push_back(joint.name);
  for (int f = 0; f < frames; ++f) {
    nlohmann::json frame = nlohmann::json::array();
    for (int j = 0; j < joints; ++j) {
      const glm::dvec3& p = positions[static_cast<size_t>(f) * joints + j];
      frame.push_back({p.x, p.y, p.z});
    }
    out["frames"].push_back(std::move(frame));
  }
  std::printf("%s\n", out.dump().c_str());
  return absl::OkStatus();
}

}  // namespace

absl::Status RunInspectCommand(const std::vector<std::string>& args) {
  FlagSpec spec;
  spec.value_flags = {"fps", "skin", "animation", "joint-map", "positions", "reference-frame"};
  ASSIGN_OR_RETURN(const CommandLine cl, ParseCommandLine(args, spec));
  if (cl.positional.size() != 1) {
    return absl::InvalidArgumentError("inspect takes exactly one FILE");
  }
  const std::string& path = cl.positional[0];
  MotionReadOptions options;
  ASSIGN_OR_RETURN(options.gltf.fps, cl.GetDouble("fps", 30.0));
  if (!(options.gltf.fps > 0.0)) return absl::InvalidArgumentError("--fps must be positive");
  options.gltf.skin = cl.Get("skin");
  options.gltf.animation = cl.Get("animation");
  ASSIGN_OR_RETURN(const MotionFormat format, FormatOfPath(path));
  ASSIGN_OR_RETURN(const Animation animation, ReadMotionFile(path, options));
  if (cl.Has("positions")) return PrintPositions(animation, cl.Get("positions"));

  std::printf("file: %s\n", path.c_str());
  if (format == MotionFormat::kGltf) PrintGltfContents(path);
  std::printf("fps: %g\nframes: %d (%.3f s)\njoints: %d\n", animation.motion.fps,
              animation.motion.frame_count(), animation.motion.frame_count() / animation.motion.fps,
              animation.skeleton.size());
  for (int j = 0; j < animation.skeleton.size(); ++j) {
    const Joint& joint = animation.skeleton.joints[j];
    const std::string parent =
        joint.parent < 0 ? "-" : animation.skeleton.joints[joint.parent].name;
    std::printf("  %3d %-32s parent %-32s %s\n", j, joint.name.c_str(), parent.c_str(),
                ChannelList(joint).c_str());
  }

  UserJointMap user_map;
  if (cl.Has("joint-map")) {
    ASSIGN_OR_RETURN(user_map, ReadUserJointMap(cl.Get("joint-map")));
  }
  const absl::StatusOr<JointMap> map =
      MapToCanonical(animation.skeleton, user_map, &animation.motion);
  if (!map.ok()) {
    std::printf("mapping to canonical joints: not possible\n  %s\n",
                std::string(map.status().message()).c_str());
    return absl::OkStatus();
  }
  std::printf("mapping to canonical joints:\n");
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const CanonicalBinding& b = map->bindings[c];
    std::printf("  %-14s <- %-32s by %s\n", std::string(kCanonicalNames[c]).c_str(),
                animation.skeleton.joints[b.joint].name.c_str(), b.rule.c_str());
  }
  for (const std::string& note : map->notes) std::printf("  note: %s\n", note.c_str());
  // The reference pose and conventions every method works in
  // (model/core/reference_pose.h); the body ratios are read in it.
  ASSIGN_OR_RETURN(const int reference_frame, cl.GetInt("reference-frame", -1));
  absl::StatusOr<ConformedSkeleton> conformed = ConformSkeleton(
      animation.skeleton, *map, &animation.motion, {reference_frame}, "reference pose");
  if (!conformed.ok()) {
    std::printf("reference pose: none (%s)\n", std::string(conformed.status().message()).c_str());
    return absl::OkStatus();
  }
  const ReferencePose& reference = conformed->reference();
  std::printf("reference pose: %s\n", reference.description.c_str());
  std::printf("  body height %.4g file units (%.1f cm)%s\n", reference.body_height,
              reference.body_height * reference.centimetres_per_unit,
              conformed->identity() ? "; the file's conventions are the project's: used as they are"
                                    : "");
  // What a learned model's trust region compares (model/core/body_ratios.h).
  const std::vector<float> s =
      SkeletonVector(CanonicalRestTransforms(conformed->skeleton(), conformed->map()));
  absl::StatusOr<BodyRatios> ratios = BodyRatiosFromSkeletonVector(s.data());
  if (!ratios.ok()) {
    std::printf("body ratios: none (%s)\n", std::string(ratios.status().message()).c_str());
    return absl::OkStatus();
  }
  std::printf("body ratios (over the hip height above the feet):");
  for (int i = 0; i < kBodyRatioCount; ++i) {
    std::printf(" %s %.3f", std::string(kBodyRatioNames[i]).c_str(), (*ratios)[i]);
  }
  std::printf("\n");
  return absl::OkStatus();
}

}  // namespace retarget
