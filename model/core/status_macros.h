// Status propagation helpers. Debian's abseil 20220623 ships no status macros,
// so the project carries its own two.
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

#define RETARGET_CONCAT_INNER_(a, b) a##b
#define RETARGET_CONCAT_(a, b) RETARGET_CONCAT_INNER_(a, b)

// Returns from the enclosing function when `expr` yields a non-OK status.
#define RETURN_IF_ERROR(expr)                            \
  do {                                                   \
    ::absl::Status retarget_status_ = (expr);            \
    if (!retarget_status_.ok()) return retarget_status_; \
  } while (0)

// `ASSIGN_OR_RETURN(auto x, StatusOrExpr());` declares `x` from the value or
// returns the error.
#define ASSIGN_OR_RETURN(lhs, expr) \
  ASSIGN_OR_RETURN_IMPL_(RETARGET_CONCAT_(retarget_statusor_, __LINE__), lhs, expr)
#define ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr)        \
  auto statusor = (expr);                                  \
  if (!statusor.ok()) return std::move(statusor).status(); \
  lhs = std::move(statusor).value()

namespace retarget {

// `status` with "`label`: " before its message and its code kept (OK stays
// OK): an error that says which file or side it is about.
inline absl::Status Prefixed(const absl::Status& status, const std::string& label) {
  if (status.ok()) return status;
  return absl::Status(status.code(), absl::StrCat(label, ": ", status.message()));
}

}  // namespace retarget
