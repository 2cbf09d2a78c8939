// Where tests find the shared motion data and scratch space.
#pragma once

#include <string>

namespace retarget::testing {

// ../shared/data (plain files: bvh/, gltf/), or "" when absent.
std::string SharedDataDir();
// build/data (unpacked archives: mixamo/, peer-san/, foreign-mocap/), or ""
// when absent.
std::string UnpackedDataDir();
// A fresh empty directory under the system temp dir, unique per call.
std::string MakeTempDir();
// The directory holding the project's binaries (build/bin).
std::string BinDir();

}  // namespace retarget::testing

// Skips the current test with a clear message when the shared data is missing.
#define REQUIRE_SHARED_DATA()                                                         \
  do {                                                                                \
    if (::retarget::testing::SharedDataDir().empty())                                 \
      GTEST_SKIP() << "shared motion data not found (expected ../shared/data beside " \
                      "the checkout); this test needs the real files";                \
  } while (0)
#define REQUIRE_UNPACKED_DATA()                                              \
  do {                                                                       \
    if (::retarget::testing::UnpackedDataDir().empty())                      \
      GTEST_SKIP() << "unpacked motion data not found in build/data (needs " \
                      "../shared/data/*.tar.gz; the build unpacks it)";      \
  } while (0)
