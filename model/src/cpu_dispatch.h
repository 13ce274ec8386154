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

// Defines `void Name(const Args&)`, running `Body` (an always-inline function of `const Args&`)
// as built for AVX-512, for AVX2 with FMA or for the baseline, whichever SelectedKernelIsa() says.
// Use at namespace equidiff scope, after Body.
#define EQUIDIFF_DISPATCHED_KERNEL(Name, Args, Body)                                                  \
  namespace {                                                                                         \
  __attribute__((target("avx512f"))) void Name##Avx512(const Args& a) { Body(a); }                   \
  __attribute__((target("avx2,fma"))) void Name##Avx2(const Args& a) { Body(a); }                    \
  void Name##Baseline(const Args& a) { Body(a); }                                                     \
  }                                                                                                   \
  void Name(const Args& a) {                                                                          \
    static const auto kernel = PickForCpu<void (*)(const Args&)>(Name##Avx512, Name##Avx2, Name##Baseline); \
    kernel(a);                                                                                        \
  }
