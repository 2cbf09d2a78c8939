#include "tests/test_data.h"

#include <atomic>
#include <filesystem>
#include <string>

#include <unistd.h>

namespace retarget::testing {

std::string SharedDataDir() {
  const std::string dir = RETARGET_SHARED_DATA;
  return std::filesystem::is_directory(dir + "/bvh") ? dir : "";
}

std::string UnpackedDataDir() {
  const std::string dir = RETARGET_UNPACKED_DATA;
  return std::filesystem::is_directory(dir + "/mixamo") ? dir : "";
}

std::string MakeTempDir() {
  static std::atomic<int> counter{0};
  const auto dir =
      std::filesystem::temp_directory_path() /
      ("retarget-test-" + std::to_string(getpid()) + "-" + std::to_string(counter.fetch_add(1)));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

std::string BinDir() { return RETARGET_BIN_DIR; }

}  // namespace retarget::testing
