// Which instruction-set version of the fp32 kernels (GEMM, attention) this process runs
// (model/src/cpu_dispatch.h picks each kernel's version from it).
#pragma once

namespace equidiff {

// The instruction set the fp32 kernels (GEMM, attention) run on, picked once per process: the best
// this CPU has (AVX-512F, else AVX2 with FMA, else the x86-64 baseline), or a lower one named by
// the environment variable EQUIDIFF_KERNELS ("avx512f", "avx2", "baseline"; how the tests run
// every version on one machine). A level the CPU lacks, or an unknown name, is logged and ignored.
// Results are bit-identical under batching within one level; levels differ by float rounding
// (FMA or not), within the parity tolerance.
enum class KernelIsa { kBaseline, kAvx2, kAvx512 };
KernelIsa SelectedKernelIsa();
const char* KernelIsaName(KernelIsa isa);  // "avx512f", "avx2", "baseline"

}  // namespace equidiff
