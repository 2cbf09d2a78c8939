// Process-wide settings of the project's binaries that speak gRPC (the
// server, the client, the bench and its echo server), made first in main,
// before any thread starts.
#pragma once

namespace retarget {

// Abseil's Mutex deadlock detector: off in builds with NDEBUG, on (abort on a
// lock-order cycle) in debug builds. Debian builds abseil without NDEBUG, so
// its detector is on by default in every binary linked against it: each lock
// of gRPC's absl::Mutex (several a frame) records the process's lock graph,
// about 100 ns more a nested lock pair and 2 % of the server's CPU at 96
// streams (docs/BENCHMARKS.md, "Abseil's deadlock detector"), and a cycle it
// finds, real or not, aborts the process. A release server keeps neither; the
// debug build (the asan preset, its tests) keeps the check, explicitly, so it
// does not depend on how abseil was built.
void SetMutexDeadlockDetectionForBuild();

// Whether SetMutexDeadlockDetectionForBuild turns the detector off here.
constexpr bool kMutexDeadlockDetectionOff =
#ifdef NDEBUG
    true;
#else
    false;
#endif

}  // namespace retarget
