#include "server/proc_stat.h"

#include <fstream>

#include "absl/status/status.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"

namespace retarget {

absl::StatusOr<ProcStat> ProcStat::Read(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) {
    return absl::NotFoundError(absl::StrCat("cannot read ", path));
  }
  return Parse(line, path);
}

absl::StatusOr<ProcStat> ProcStat::Parse(const std::string& line, const std::string& path) {
  const size_t name_end = line.rfind(')');
  if (name_end == std::string::npos) {
    return absl::DataLossError(absl::StrCat(path, ": no name field"));
  }
  ProcStat stat;
  stat.path_ = path;
  stat.fields_ = absl::StrSplit(absl::string_view(line).substr(name_end + 1),
                                absl::ByAnyChar(" \n"), absl::SkipEmpty());
  return stat;
}

absl::StatusOr<std::string> ProcStat::Field(int number) const {
  if (number < 3) {
    return absl::InvalidArgumentError(
        absl::StrCat("field ", number, " of ", path_, ": only fields from 3 on are kept"));
  }
  if (static_cast<size_t>(number - 3) >= fields_.size()) {
    return absl::DataLossError(
        absl::StrCat(path_, ": no field ", number, " (", fields_.size() + 2, " fields)"));
  }
  return fields_[number - 3];
}

absl::StatusOr<long long> ProcStat::Number(int number) const {
  absl::StatusOr<std::string> field = Field(number);
  if (!field.ok()) return field.status();
  long long value = 0;
  if (!absl::SimpleAtoi(*field, &value)) {
    return absl::DataLossError(
        absl::StrCat(path_, ": field ", number, " is '", *field, "', not a number"));
  }
  return value;
}

}  // namespace retarget
