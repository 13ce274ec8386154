// Binds the HTTP/JSON API's handlers (api/http_json_service.h) to its listener
// (transport/http_listener.h): the routes, and the JSON body of the listener's own errors
// (413 for a body over --max_message_bytes, 404, a request it cannot parse).
#pragma once

#include "ops/metrics.h"

#include <memory>

#include "absl/status/statusor.h"
#include "api/http_json_service.h"
#include "transport/http_listener.h"

namespace equidiff::server {

// Routes: POST /v1/predict, POST /v1/predict:stream, GET /v1/model, GET /healthz, and the
// static files of options.web_dir. `service` must outlive the listener.
// `metrics` (may be null) is also served at GET /metrics, so the web page on this origin can chart
// it (the metrics port is another origin, which a browser will not read from).
absl::StatusOr<std::unique_ptr<HttpListener>> StartHttpApi(HttpListenerOptions options, HttpJsonService* service,
                                                           const Metrics* metrics = nullptr);

}  // namespace equidiff::server
