#include "api/trace_context.h"

#include <cstdint>
#include <random>

namespace equidiff::server {
namespace {

bool IsHex(std::string_view s) {
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

bool AllZero(std::string_view s) { return s.find_first_not_of('0') == std::string_view::npos; }

std::string RandomHex(int digits) {
  thread_local std::mt19937_64 gen{std::random_device{}()};
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  while (static_cast<int>(out.size()) < digits) {
    uint64_t v = gen();
    for (int i = 0; i < 16 && static_cast<int>(out.size()) < digits; ++i, v >>= 4) out.push_back(kHex[v & 15]);
  }
  if (AllZero(out)) out.back() = '1';  // all-zero ids are invalid
  return out;
}

}  // namespace

std::string TraceContext::Header() const { return "00-" + trace_id + "-" + span_id + "-" + flags; }

TraceContext TraceFromHeader(std::string_view h) {
  TraceContext t;
  t.span_id = RandomHex(16);
  // 00-<32>-<16>-<2>: 55 characters.
  if (h.size() == 55 && h.substr(0, 3) == "00-" && h[35] == '-' && h[52] == '-') {
    const std::string_view trace = h.substr(3, 32), parent = h.substr(36, 16), flags = h.substr(53, 2);
    if (IsHex(trace) && IsHex(parent) && IsHex(flags) && !AllZero(trace) && !AllZero(parent)) {
      t.trace_id = std::string(trace);
      t.parent_id = std::string(parent);
      t.flags = std::string(flags);
      t.from_caller = true;
      return t;
    }
  }
  t.trace_id = RandomHex(32);
  return t;
}

}  // namespace equidiff::server
