// W3C Trace Context (https://www.w3.org/TR/trace-context/): the `traceparent` a caller sends in
// gRPC metadata or an HTTP header, "00-<32 hex trace id>-<16 hex parent span id>-<2 hex flags>".
// A valid one is taken up (its trace id logged and echoed back with a new span id, the server's);
// a missing or invalid one gets a fresh trace id.
#pragma once

#include <string>
#include <string_view>

namespace equidiff::server {

struct TraceContext {
  std::string trace_id;   // 32 lowercase hex digits, not all zero
  std::string parent_id;  // the caller's span (16 hex), empty when the trace is fresh
  std::string span_id;    // this call's span, 16 hex, new for every call
  std::string flags = "01";
  bool from_caller = false;  // the caller sent a valid traceparent

  // "00-<trace_id>-<span_id>-<flags>": what the server echoes back.
  std::string Header() const;
};

// Takes up `header` when it is a valid version-00 traceparent (lowercase hex, ids not all
// zero), else starts a fresh trace; either way the span id is new.
TraceContext TraceFromHeader(std::string_view header);

}  // namespace equidiff::server
