// ServerOptions for an in-process test server: the binary's defaults (precision, threads,
// limits: one source, inference_server.h) but on loopback ports the kernel picks, the metrics
// endpoint included, so that tests never bind a fixed or public port.
#pragma once

#include "ops/inference_server.h"

namespace equidiff::testing {

inline server::ServerOptions LoopbackServerOptions() {
  server::ServerOptions o;
  o.address = "127.0.0.1:0";
  o.metrics_address = "127.0.0.1:0";
  return o;
}

}  // namespace equidiff::testing
