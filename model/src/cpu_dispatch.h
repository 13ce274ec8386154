// Picks one of a kernel's instruction-set versions for the CPU this process runs on. GCC's
// function multiversioning would not do: callers in other files see only a declaration and bind
// to the baseline version. Versions are compiled with __attribute__((target(...))) and the
// kernel bodies they share are always inlined into each, so each is built for its own set.
#pragma once

#include "equidiff/kernel_isa.h"

namespace equidiff {

template <typename Fn>
Fn PickForCpu(Fn avx512, Fn avx2, Fn baseline) {
  switch (SelectedKernelIsa()) {
    case KernelIsa::kAvx512: return avx512;
    case KernelIsa::kAvx2: return avx2;
    case KernelIsa::kBaseline: break;
  }
  return baseline;
}

}  // namespace equidiff
