// What foot planting (model/core/foot_planting.h) adds to each frame of a live
// stream: FootPlanter::Step on one output frame, for a Mixamo-size target
// (65 joints: the 22 canonical ones plus 43 fingers and extras, as the shared
// data's rigs have) and the procedural walk, whose feet plant and release.
// Target (issue "Feet that stay planted"): under 0.05 ms per frame.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <string>
#include <vector>

#include "model/core/copy_retarget.h"
#include "model/core/foot_planting.h"
#include "model/core/forward_kinematics.h"
#include "model/core/procedural.h"

namespace retarget {
namespace {

// The short_legs humanoid with `extra` joints hung under the hands and head
// (at rest; they only cost FK), so the planter walks a full-size hierarchy.
Skeleton TargetWithExtras(int extra) {
  Skeleton skeleton = MakeHumanoid(*HumanoidPreset("short_legs"));
  const int parents[] = {skeleton.Find("LeftHand"), skeleton.Find("RightHand"),
                         skeleton.Find("Head")};
  for (int i = 0; i < extra; ++i) {
    Joint joint;
    joint.name = "Extra" + std::to_string(i);
    joint.parent = i < 3 ? parents[i] : skeleton.size() - 3;
    joint.rest.translation = glm::dvec3(0.0, 2.0, 0.0);
    skeleton.joints.push_back(joint);
  }
  return skeleton;
}

void BM_FootPlanterStep(benchmark::State& state) {
  const int frames = 240;
  Animation source = *MakeProceduralAnimation("average", "walk", frames, 120.0);
  const JointMap source_map = *MapToCanonical(source.skeleton);
  const Skeleton target = TargetWithExtras(static_cast<int>(state.range(0)) - 22);
  const JointMap target_map = *MapToCanonical(target);
  const Motion copy = *CopyRetarget(source, source_map, target, target_map);
  const std::vector<Transform> source_world =
      CanonicalWorldTransforms(source.skeleton, source_map, source.motion);
  FootPlanter planter = *FootPlanter::Create(CanonicalRestTransforms(source.skeleton, source_map),
                                             target, target_map, 120.0);
  Motion scratch = copy;
  int frame = 0;
  for (auto _ : state) {
    planter.Step(&source_world[static_cast<size_t>(frame) * kCanonicalJointCount], frame, &scratch);
    benchmark::DoNotOptimize(scratch.rotations.data());
    if (++frame == frames) {
      state.PauseTiming();
      frame = 0;
      scratch = copy;
      planter.Reset();
      state.ResumeTiming();
    }
  }
  state.counters["joints"] = target.size();
}
BENCHMARK(BM_FootPlanterStep)->Arg(22)->Arg(65)->Arg(128);

}  // namespace
}  // namespace retarget

BENCHMARK_MAIN();
