#include "equidiff/kernel_isa.h"

#include <cstdlib>
#include <cstring>

#include "spdlog/spdlog.h"

namespace equidiff {
namespace {

KernelIsa BestForCpu() {
  __builtin_cpu_init();
  if (__builtin_cpu_supports("avx512f")) return KernelIsa::kAvx512;
  if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return KernelIsa::kAvx2;
  return KernelIsa::kBaseline;
}

KernelIsa Select() {
  const KernelIsa best = BestForCpu();
  const char* asked = std::getenv("EQUIDIFF_KERNELS");
  if (asked == nullptr || *asked == '\0') return best;
  for (KernelIsa isa : {KernelIsa::kBaseline, KernelIsa::kAvx2, KernelIsa::kAvx512}) {
    if (std::strcmp(asked, KernelIsaName(isa)) != 0) continue;
    if (isa <= best) return isa;
    spdlog::warn("EQUIDIFF_KERNELS={}: this CPU has no {}; using {}", asked, asked, KernelIsaName(best));
    return best;
  }
  spdlog::warn("EQUIDIFF_KERNELS={}: expected avx512f, avx2 or baseline; using {}", asked, KernelIsaName(best));
  return best;
}

}  // namespace

KernelIsa SelectedKernelIsa() {
  static const KernelIsa isa = Select();
  return isa;
}

const char* KernelIsaName(KernelIsa isa) {
  switch (isa) {
    case KernelIsa::kAvx512: return "avx512f";
    case KernelIsa::kAvx2: return "avx2";
    case KernelIsa::kBaseline: break;
  }
  return "baseline";
}

}  // namespace equidiff
