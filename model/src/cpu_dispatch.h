// Picks one of a kernel's instruction-set versions from the CPU this process runs on. GCC's
// function multiversioning would not do: callers in other files see only a declaration and bind
// to the baseline version. Versions are compiled with __attribute__((target(...))) and the
// kernel bodies they share are always inlined into each, so each is built for its own set.
#pragma once

namespace equidiff {

template <typename Fn>
Fn PickForCpu(Fn avx512, Fn avx2, Fn baseline) {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) return avx512;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return avx2;
  return baseline;
}

}  // namespace equidiff
