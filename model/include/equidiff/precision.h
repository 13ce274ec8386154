// The arithmetic of the denoiser's channel-mixing products, chosen once per engine (per server,
// per evaluator run): fp32 (model/src/gemm.cc); bf16 weights and activations with fp32
// accumulation (model/src/gemm_bf16.cc); or int8, which is bf16 except that the blocks' square
// maps (W_q/W_k/W_z, W_o, VNReLU's W_1/U, W_2: nearly all of the multiply-adds) run in int8 with
// exact int32 sums (model/src/gemm_int8.cc). Every output element's arithmetic is fixed, so
// batching is bit-identical within a precision; the precisions differ from each other by their
// rounding (docs/precision.md).
#pragma once

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace equidiff {

enum class Precision { kFp32, kBf16, kInt8 };

// "fp32", "bf16" or "int8".
const char* PrecisionName(Precision p);
// Parses "fp32" / "bf16" / "int8"; anything else is INVALID_ARGUMENT saying what is accepted.
absl::StatusOr<Precision> ParsePrecision(absl::string_view name);

// True where this CPU has AVX512-BF16 (with the OS saving AVX-512 state) and the environment
// does not set EQUIDIFF_DISABLE_BF16 to a value other than "" or "0" (how the fallback is tested
// on a machine that has BF16).
bool Bf16Available();
// Bf16Available() and AVX512-VNNI, and EQUIDIFF_DISABLE_INT8 unset (or "" / "0").
bool Int8Available();

// `requested`, except where it is not available: int8 falls back to bf16 (or fp32), bf16 to
// fp32, with one warning logged.
Precision ResolvePrecision(Precision requested);

// absl flag support, so `--precision` is refused by the flag parser itself, naming the flag
// ("Illegal value 'x' specified for flag 'precision'; expected fp32, bf16 or int8").
bool AbslParseFlag(absl::string_view text, Precision* p, std::string* error);
std::string AbslUnparseFlag(Precision p);

}  // namespace equidiff
