#include "ops/http_endpoint.h"

#include <sys/socket.h>
#include <unistd.h>

#include "absl/strings/str_cat.h"
#include "httplib.h"
#include "transport/listen_address.h"

namespace equidiff::server {
namespace {

constexpr char kFlag[] = "--metrics_address";

// httplib's default options add SO_REUSEPORT, which lets a second server bind the same port
// without an error and steal half the scrapes. SO_REUSEADDR alone does not.
void ReuseAddressOnly(int sock) {
  const int yes = 1;
  setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
}

void AddRoutes(httplib::Server& http, const Metrics* metrics, std::function<bool()> serving) {
  http.Get("/metrics", [metrics](const httplib::Request&, httplib::Response& res) {
    res.set_content(metrics->Render(), "text/plain; version=0.0.4");
  });
  http.Get("/healthz", [serving = std::move(serving)](const httplib::Request&, httplib::Response& res) {
    const bool up = serving();
    res.status = up ? 200 : 503;
    res.set_content(up ? "SERVING\n" : "NOT_SERVING\n", "text/plain");
  });
}

// httplib's bind says only yes or no; binding once ourselves gives the reason.
absl::Status WhyBindFailed(const HostPort& hp) {
  auto fd = BindListener(hp, kFlag);
  if (!fd.ok()) return fd.status();
  close(*fd);
  return absl::UnavailableError(absl::StrCat(kFlag, " ", hp.host, ":", hp.port, ": cannot listen"));
}

}  // namespace

absl::StatusOr<std::unique_ptr<HttpEndpoint>> HttpEndpoint::Start(const std::string& address, const Metrics* metrics,
                                                                   std::function<bool()> serving) {
  auto hp = ParseHostPort(address, kFlag);
  if (!hp.ok()) return hp.status();
  std::unique_ptr<HttpEndpoint> e(new HttpEndpoint());
  e->http_ = std::make_unique<httplib::Server>();
  httplib::Server& http = *e->http_;
  http.set_socket_options(ReuseAddressOnly);
  http.new_task_queue = [] { return new httplib::ThreadPool(kWorkers); };
  http.set_read_timeout(1, 0);
  http.set_write_timeout(5, 0);
  http.set_keep_alive_max_count(1);
  AddRoutes(http, metrics, std::move(serving));
  e->port_ = hp->port == 0 ? http.bind_to_any_port(hp->host) : (http.bind_to_port(hp->host, hp->port) ? hp->port : -1);
  if (e->port_ <= 0) return WhyBindFailed(*hp);
  e->thread_ = std::thread([h = e->http_.get()] { h->listen_after_bind(); });
  // stop() does nothing until the listen loop runs: wait for it, or a stop right after start
  // would leave the thread in accept() forever.
  for (int i = 0; i < 5000 && !http.is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  return e;
}

HttpEndpoint::~HttpEndpoint() {
  if (thread_.joinable()) {
    http_->stop();
    thread_.join();
  }
}

}  // namespace equidiff::server
