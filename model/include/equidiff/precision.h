// The arithmetic of the denoiser's channel-mixing products, chosen once per engine (per server,
// per evaluator run): fp32 (model/src/gemm.cc) or bf16 weights and activations with fp32
// accumulation (model/src/gemm_bf16.cc). Either way the summation order of every output element is
// fixed, so batching is bit-identical within a precision; the two precisions differ from each
// other by bf16 rounding (docs/precision.md).
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace equidiff {

enum class Precision { kFp32, kBf16 };

// "fp32" or "bf16".
const char* PrecisionName(Precision p);
// Parses "fp32" / "bf16"; anything else is INVALID_ARGUMENT saying what is accepted.
absl::StatusOr<Precision> ParsePrecision(absl::string_view name);

// True where this CPU has AVX512-BF16 (with the OS saving AVX-512 state) and the environment
// does not set EQUIDIFF_DISABLE_BF16 to a value other than "" or "0" (how the fallback is tested
// on a machine that has BF16).
bool Bf16Available();

// `requested`, except bf16 where Bf16Available() is false: then fp32, with one warning logged.
Precision ResolvePrecision(Precision requested);

// absl flag support, so `--precision` is refused by the flag parser itself, naming the flag
// ("Illegal value 'x' specified for flag 'precision'; expected fp32 or bf16").
bool AbslParseFlag(absl::string_view text, Precision* p, std::string* error);
std::string AbslUnparseFlag(Precision p);

}  // namespace equidiff
