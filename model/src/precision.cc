#include "equidiff/precision.h"

#include <cstdlib>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "equidiff/gemm_bf16.h"
#include "spdlog/spdlog.h"

namespace equidiff {

const char* PrecisionName(Precision p) { return p == Precision::kBf16 ? "bf16" : "fp32"; }

absl::StatusOr<Precision> ParsePrecision(absl::string_view name) {
  if (name == "fp32") return Precision::kFp32;
  if (name == "bf16") return Precision::kBf16;
  return absl::InvalidArgumentError(absl::StrCat("'", name, "' is not a precision: expected fp32 or bf16"));
}

bool Bf16Available() {
  const char* off = std::getenv("EQUIDIFF_DISABLE_BF16");
  if (off != nullptr && off[0] != '\0' && std::strcmp(off, "0") != 0) return false;
  return CpuHasBf16();
}

Precision ResolvePrecision(Precision requested) {
  if (requested != Precision::kBf16 || Bf16Available()) return requested;
  spdlog::warn("precision bf16 requested, but {}: using fp32",
               CpuHasBf16() ? "EQUIDIFF_DISABLE_BF16 is set" : "this CPU has no AVX512-BF16");
  return Precision::kFp32;
}

bool AbslParseFlag(absl::string_view text, Precision* p, std::string* error) {
  auto parsed = ParsePrecision(text);
  if (!parsed.ok()) {
    *error = "expected fp32 or bf16";
    return false;
  }
  *p = *parsed;
  return true;
}

std::string AbslUnparseFlag(Precision p) { return PrecisionName(p); }

}  // namespace equidiff
