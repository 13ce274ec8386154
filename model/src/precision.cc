#include "equidiff/precision.h"

#include <cstdlib>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "equidiff/gemm_bf16.h"
#include "equidiff/gemm_int8.h"
#include "spdlog/spdlog.h"

namespace equidiff {
namespace {

constexpr char kAccepted[] = "expected fp32, bf16 or int8";

bool DisabledByEnvironment(const char* variable) {
  const char* off = std::getenv(variable);
  return off != nullptr && off[0] != '\0' && std::strcmp(off, "0") != 0;
}

}  // namespace

const char* PrecisionName(Precision p) {
  switch (p) {
    case Precision::kBf16: return "bf16";
    case Precision::kInt8: return "int8";
    default: return "fp32";
  }
}

absl::StatusOr<Precision> ParsePrecision(absl::string_view name) {
  if (name == "fp32") return Precision::kFp32;
  if (name == "bf16") return Precision::kBf16;
  if (name == "int8") return Precision::kInt8;
  return absl::InvalidArgumentError(absl::StrCat("'", name, "' is not a precision: ", kAccepted));
}

bool Bf16Available() { return !DisabledByEnvironment("EQUIDIFF_DISABLE_BF16") && CpuHasBf16(); }

bool Int8Available() { return Bf16Available() && !DisabledByEnvironment("EQUIDIFF_DISABLE_INT8") && CpuHasVnni(); }

Precision ResolvePrecision(Precision requested) {
  if (requested == Precision::kInt8 && !Int8Available()) {
    const Precision fallback = Bf16Available() ? Precision::kBf16 : Precision::kFp32;
    spdlog::warn("precision int8 requested, but {}: using {}",
                 !Bf16Available() ? "bf16 is not available"
                 : CpuHasVnni()   ? "EQUIDIFF_DISABLE_INT8 is set"
                                  : "this CPU has no AVX512-VNNI",
                 PrecisionName(fallback));
    return fallback;
  }
  if (requested != Precision::kBf16 || Bf16Available()) return requested;
  spdlog::warn("precision bf16 requested, but {}: using fp32",
               CpuHasBf16() ? "EQUIDIFF_DISABLE_BF16 is set" : "this CPU has no AVX512-BF16");
  return Precision::kFp32;
}

bool AbslParseFlag(absl::string_view text, Precision* p, std::string* error) {
  auto parsed = ParsePrecision(text);
  if (!parsed.ok()) {
    *error = kAccepted;
    return false;
  }
  *p = *parsed;
  return true;
}

std::string AbslUnparseFlag(Precision p) { return PrecisionName(p); }

}  // namespace equidiff
