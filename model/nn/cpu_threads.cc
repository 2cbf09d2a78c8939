#include "model/nn/cpu_threads.h"

#include <dlfcn.h>

#include <torch/torch.h>

#include "absl/strings/str_format.h"

namespace retarget {
namespace {

using SetThreadsFn = void (*)(int);
using GetThreadsFn = int (*)();

// OpenBLAS's own entry points, when it is the BLAS in this process.
SetThreadsFn OpenBlasSet() {
  return reinterpret_cast<SetThreadsFn>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
}
GetThreadsFn OpenBlasGet() {
  return reinterpret_cast<GetThreadsFn>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
}

}  // namespace

CpuThreads DefaultServingThreads() { return CpuThreads{}; }

void ApplyCpuThreads(const CpuThreads& threads) {
  if (threads.torch_threads > 0) torch::set_num_threads(threads.torch_threads);
  if (threads.blas_threads > 0) {
    if (SetThreadsFn set = OpenBlasSet()) set(threads.blas_threads);
  }
}

std::string DescribeCpuThreads() {
  const GetThreadsFn get = OpenBlasGet();
  return absl::StrFormat("torch %d thread%s, %s", torch::get_num_threads(),
                         torch::get_num_threads() == 1 ? "" : "s",
                         get ? absl::StrFormat("OpenBLAS %d thread%s", get(), get() == 1 ? "" : "s")
                             : std::string("BLAS threads unknown (not OpenBLAS)"));
}

}  // namespace retarget
