#include "ops/http_api.h"

#include "absl/strings/str_cat.h"

namespace equidiff::server {
namespace {

HttpCall ToCall(const HttpRequest& r) { return {r.body, r.peer, r.header, r.client_gone}; }

HttpResponse ToResponse(HttpReply r) {
  HttpResponse out;
  out.status = r.status;
  out.content_type = std::move(r.content_type);
  out.body = std::move(r.body);
  out.headers = std::move(r.headers);
  out.stream = std::move(r.stream);
  return out;
}

HttpHandler Bind(HttpJsonService* service, HttpReply (HttpJsonService::*method)(const HttpCall&)) {
  return [service, method](const HttpRequest& r) { return ToResponse((service->*method)(ToCall(r))); };
}

}  // namespace

absl::StatusOr<std::unique_ptr<HttpListener>> StartHttpApi(HttpListenerOptions options, HttpJsonService* service,
                                                           const Metrics* metrics) {
  const size_t limit = options.max_body_bytes;
  options.error_reply = [limit](int status) {
    absl::Status s;
    if (status == 413)
      s = absl::ResourceExhaustedError(
          absl::StrCat("request body is larger than the server's limit of ", limit, " bytes (--max_message_bytes)"));
    else if (status == 404)
      s = absl::NotFoundError("no such route (POST /v1/predict, POST /v1/predict:stream, GET /v1/model, GET /healthz, GET /metrics)");
    else if (status == 408)
      s = absl::DeadlineExceededError("the request did not arrive within the server's read timeout");
    else if (status < 500)
      s = absl::InvalidArgumentError(absl::StrCat("the HTTP request could not be read (", status, ")"));
    else
      s = absl::InternalError(absl::StrCat("HTTP ", status));
    HttpResponse r = ToResponse(HttpJsonService::ErrorReply(s));
    r.status = status;
    return r;
  };
  std::vector<HttpRoute> routes = {
      {"POST", "/v1/predict", Bind(service, &HttpJsonService::Predict)},
      {"POST", "/v1/predict:stream", Bind(service, &HttpJsonService::PredictStream)},
      {"GET", "/v1/model", Bind(service, &HttpJsonService::ModelInfo)},
      {"GET", "/healthz", [service](const HttpRequest& r) { return ToResponse(service->Health(ToCall(r))); }},
  };
  if (metrics)
    routes.push_back({"GET", "/metrics", [metrics](const HttpRequest&) {
                        HttpResponse r;
                        r.status = 200;
                        r.content_type = "text/plain; version=0.0.4";
                        r.body = metrics->Render();
                        return r;
                      }});
  return HttpListener::Start(std::move(options), std::move(routes));
}

}  // namespace equidiff::server
