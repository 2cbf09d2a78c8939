// The fields of a Linux /proc/PID/stat (or /proc/PID/task/TID/stat) line,
// stat(5): what the server reads of its threads' scheduling and the bench of
// the server's CPU time. Field 2, the name, is in parentheses and may itself
// hold spaces and parentheses, so the fields are counted from its last ')'.
// No gRPC or LibTorch here (the bench links it alone).
#pragma once

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace retarget {

class ProcStat {
 public:
  // Reads `path` (e.g. "/proc/123/stat"): NotFound when it cannot be read,
  // DataLoss when its line has no name field.
  static absl::StatusOr<ProcStat> Read(const std::string& path);
  // The same from a line's text.
  static absl::StatusOr<ProcStat> Parse(const std::string& line, const std::string& path);

  // Field `number` of stat(5), counted from 1 (3: the state, 14: utime, 41:
  // the scheduling policy); DataLoss naming the path when the line is shorter,
  // InvalidArgument for 1 and 2 (the pid and the name are not kept).
  absl::StatusOr<std::string> Field(int number) const;
  // The same as a number; DataLoss when it is not one.
  absl::StatusOr<long long> Number(int number) const;

 private:
  std::string path_;
  std::vector<std::string> fields_;  // fields 3, 4, ...
};

}  // namespace retarget
