// SHA-256 (FIPS 180-4), enough to checksum checkpoint weights without OpenSSL.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace retarget {

class Sha256 {
 public:
  Sha256();
  void Update(const void* data, size_t size);
  void Update(std::string_view data) { Update(data.data(), data.size()); }
  // The digest; the object must not be updated afterwards.
  std::array<uint8_t, 32> Finish();
  // Finish() as 64 lowercase hex digits.
  std::string FinishHex();

 private:
  void Block(const uint8_t* block);
  std::array<uint32_t, 8> state_;
  std::array<uint8_t, 64> buffer_;
  size_t buffered_ = 0;
  uint64_t total_bytes_ = 0;
};

std::string Sha256Hex(std::string_view data);

struct FileDigest {
  std::string sha256;  // lowercase hex
  int64_t size_bytes = 0;
};
// Streams the file. NotFound when it cannot be opened, DataLoss on a read error.
absl::StatusOr<FileDigest> Sha256File(const std::string& path);

}  // namespace retarget
