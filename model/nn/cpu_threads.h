// CPU thread settings of the network. Two pools compete for the cores: LibTorch's
// intra-op threads (OpenMP in Debian's build: elementwise ops, torch::set_num_threads)
// and the BLAS library's own threads (Debian's libtorch calls OpenBLAS for every
// matrix product; libopenblas0-pthread keeps a pthread pool sized by
// OPENBLAS_NUM_THREADS, default one per core). Both busy-wait between calls, so
// more than one pool per core slows everything down (docs/BENCHMARKS.md).
// No LibTorch in this header.
#pragma once

#include <string>

namespace retarget {

struct CpuThreads {
  int torch_threads = 1;  // torch::set_num_threads (this thread's OpenMP team too)
  int blas_threads = 1;   // openblas_set_num_threads; 0 = leave OpenBLAS as configured
};

// The serving default measured best on a 2-core machine (docs/BENCHMARKS.md).
CpuThreads DefaultServingThreads();

// Applies `threads` (call it on every thread that runs network steps: with
// OpenMP the torch setting is per thread). BLAS threads are set only when the
// process runs OpenBLAS (looked up at run time); otherwise they are ignored.
void ApplyCpuThreads(const CpuThreads& threads);

// What is in effect for the calling thread, e.g. "torch 1 thread, OpenBLAS 2 threads".
std::string DescribeCpuThreads();

}  // namespace retarget
