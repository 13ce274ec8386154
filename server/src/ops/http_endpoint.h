// The plaintext HTTP side of the server, for probes and scrapers: GET /metrics (Prometheus
// text) and GET /healthz (200 SERVING / 503 NOT_SERVING, for HTTP liveness and readiness
// probes, which cannot present a client certificate when gRPC runs with mutual TLS).
//
// It is bound before gRPC starts, so a bad or taken --metrics_address stops start-up with a
// clear error. Slow or idle connections cannot starve scrapes: 32 workers (httplib's default
// is 8), a 1 s read timeout and one request per connection.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "ops/metrics.h"

namespace httplib {
class Server;
}

namespace equidiff::server {

class HttpEndpoint {
 public:
  static constexpr int kWorkers = 32;

  // Binds `address` (HOST:PORT; port 0 picks one) and starts serving. `serving` answers /healthz.
  static absl::StatusOr<std::unique_ptr<HttpEndpoint>> Start(const std::string& address, const Metrics* metrics,
                                                             std::function<bool()> serving);
  ~HttpEndpoint();  // stops and joins

  int port() const { return port_; }

 private:
  HttpEndpoint() = default;
  std::unique_ptr<httplib::Server> http_;
  std::thread thread_;
  int port_ = 0;
};

}  // namespace equidiff::server
