#include "model/nn/precision.h"

#if defined(__x86_64__) && defined(__clang__) && __clang_major__ < 16
#include <cpuid.h>
#endif

#include <string>

#include "absl/strings/str_cat.h"

namespace retarget {

bool CpuHasNativeBf16() {
#if defined(__x86_64__) && defined(__clang__) && __clang_major__ < 16
  // clang 14 (the fuzz and sanitizer builds) knows no "amx-bf16" feature
  // string: AMX-BF16 is CPUID leaf 7's EDX bit 22, usable once the OS saves
  // the tile state (XCR0 bits 17 and 18).
  unsigned eax = 0, ebx = 0, ecx = 0, edx = 0;
  bool amx_bf16 = false;
  const bool osxsave = __get_cpuid(1, &eax, &ebx, &ecx, &edx) && (ecx >> 27 & 1);
  if (osxsave && __get_cpuid_count(7, 0, &eax, &ebx, &ecx, &edx) && (edx >> 22 & 1)) {
    unsigned xcr0_low = 0, xcr0_high = 0;
    __asm__("xgetbv" : "=a"(xcr0_low), "=d"(xcr0_high) : "c"(0));
    amx_bf16 = (xcr0_low & 0x60000u) == 0x60000u;
  }
  return __builtin_cpu_supports("avx512bf16") || amx_bf16;
#elif defined(__x86_64__) && defined(__GNUC__)
  return __builtin_cpu_supports("avx512bf16") || __builtin_cpu_supports("amx-bf16");
#else
  return false;
#endif
}

absl::StatusOr<Precision> ParsePrecision(std::string_view name, bool cuda_device) {
  if (name == "fp32") return Precision::kFloat32;
  if (name == "bf16") return Precision::kBFloat16;
  if (name == "auto") {
    return !cuda_device && CpuHasNativeBf16() ? Precision::kBFloat16 : Precision::kFloat32;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("precision '", std::string(name), "' is not one of 'fp32', 'bf16', 'auto'"));
}

const char* PrecisionName(Precision precision) {
  return precision == Precision::kBFloat16 ? "bf16" : "fp32";
}

}  // namespace retarget
