#include "model/checkpoint/sha256.h"

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

namespace retarget {
namespace {

TEST(Sha256Test, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  EXPECT_EQ(Sha256Hex(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256Test, IncrementalUpdatesMatchOneShot) {
  const std::string text(1000, 'x');
  for (size_t chunk : {1u, 3u, 63u, 64u, 65u, 200u}) {
    Sha256 sha;
    for (size_t i = 0; i < text.size(); i += chunk) {
      sha.Update(std::string_view(text).substr(i, chunk));
    }
    EXPECT_EQ(sha.FinishHex(), Sha256Hex(text)) << "chunk " << chunk;
  }
}

TEST(Sha256Test, FileDigestAndMissingFile) {
  const std::string path =
      (std::filesystem::path(::testing::TempDir()) / "sha256_test_file.bin").string();
  {
    std::ofstream out(path, std::ios::binary);
    out << std::string(1000000, 'a');
  }
  absl::StatusOr<FileDigest> digest = Sha256File(path);
  ASSERT_TRUE(digest.ok()) << digest.status();
  EXPECT_EQ(digest->sha256, "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  EXPECT_EQ(digest->size_bytes, 1000000);
  std::remove(path.c_str());
  EXPECT_EQ(Sha256File(path).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace retarget
