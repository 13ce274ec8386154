// Wires the pieces into one process: engine, scheduler, gRPC service (+ health and
// reflection) on a socket we accept on ourselves, and the HTTP endpoint (/metrics, /healthz).
// Start() refuses to run on a bad weights file, a bad or taken address, or bad TLS files,
// before anything reports SERVING.
#pragma once

#include <memory>
#include <string>
#include <thread>

#include "absl/status/statusor.h"
#include "equidiff/engine.h"
#include "transport/connection_acceptor.h"
#include "grpcpp/grpcpp.h"
#include "ops/http_api.h"
#include "ops/http_endpoint.h"
#include "ops/admin_service.h"
#include "ops/lifecycle.h"
#include "ops/metrics.h"
#include "ops/model_manager.h"
#include "scheduling/scheduler.h"
#include "api/service.h"
#include "transport/tls_options.h"

namespace equidiff::server {

// The one source of the server's defaults: equidiff_server's flags take theirs from a
// default-constructed ServerOptions (main.cc), and in-process test servers get the same.
struct ServerOptions {
  std::string address = "0.0.0.0:50051";          // port 0 picks a free port
  std::string metrics_address = "0.0.0.0:9090";   // /metrics and /healthz; empty = no endpoint
  TlsOptions tls;                                  // gRPC and HTTP/JSON ports; /metrics stays plaintext for probes
  SchedulerOptions scheduler;                      // its thread counts are set by Start from the two below
  // 0: from the CPUs this process may use (cpu_budget.h: affinity and cgroup quota).
  int compute_threads = 0;  // batches stepping in parallel
  int step_threads = 0;     // threads splitting each batch's steps
  Limits limits;
  int max_message_bytes = 4 << 20;
  // bf16: measured within the seed-to-seed spread of fp32 and faster (docs/precision.md).
  Precision precision = Precision::kBf16;
  // The HTTP/JSON API (docs/http-api.md): its own listener, TLS as the gRPC port (tls above),
  // bodies up to max_message_bytes. Empty address = off.
  std::string http_address;
  int http_threads = 16;          // connections served at once
  int http_timeout_seconds = 10;  // read and write timeout of each connection
  std::string web_dir = EQUIDIFF_DEFAULT_WEB_DIR;  // GET / and /web/...: the browser page's files; empty = none
  std::string request_log;        // "stderr" or a file: one JSON line per call; empty = off
  // Serve equidiff.v1.Admin (ReloadWeights) on the gRPC port: for operators only
  // (docs/serving.md#reloading-weights). Reload() works either way.
  bool enable_admin_rpc = false;
  // What SIGTERM/SIGINT start (Shutdown's arguments in main.cc; lifecycle.h has the states).
  double lame_duck_seconds = 5;  // health NOT_SERVING while calls are still served
  double drain_seconds = 10;     // then how long running calls may finish
};

class InferenceServer {
 public:
  static absl::StatusOr<std::unique_ptr<InferenceServer>> Start(const std::string& weights_path, ServerOptions options);
  ~InferenceServer();

  int port() const { return port_; }
  int metrics_port() const { return metrics_port_; }
  int http_port() const { return http_port_; }  // the HTTP/JSON API's (0 when off)
  // The weights serving new calls now. engine()'s reference is good until the next reload.
  const Engine& engine() const { return *models_->current()->engine; }
  std::shared_ptr<const ServedModel> model() const { return models_->current(); }
  // Loads, validates and switches to `path` (empty: the startup --weights file); what the
  // admin RPC and SIGHUP call. On error the old weights keep serving (model_manager.h).
  absl::StatusOr<ModelManager::Reloaded> ReloadWeights(const std::string& path, const std::string& expected_sha256 = {}) {
    return models_->Reload(path, expected_sha256);
  }
  Metrics& metrics() { return metrics_; }

  // Health goes NOT_SERVING at once. With `lame_duck` > 0 calls are still admitted and served
  // for that long (LAME_DUCK), then the listening socket closes and GOAWAY tells clients to go
  // elsewhere; with 0, new calls get UNAVAILABLE at once. Running calls may finish until `grace`
  // runs out (then they are cancelled), then the server stops (lifecycle.h has the states).
  // Safe to call more than once; blocks until STOPPED.
  void Shutdown(std::chrono::milliseconds grace, std::chrono::milliseconds lame_duck = {});
  Lifecycle& lifecycle() { return lifecycle_; }
  void Wait() { server_->Wait(); }

 private:
  InferenceServer() = default;
  absl::Status StartHttpApiAndLog(const ServerOptions& options);
  Metrics metrics_;
  std::unique_ptr<ModelManager> models_;
  std::unique_ptr<RequestLog> request_log_;  // outlives the scheduler and the services, which write to it
  std::unique_ptr<Scheduler> scheduler_;
  std::unique_ptr<EquiDiffService> service_;
  std::unique_ptr<AdminService> admin_;  // with enable_admin_rpc
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<ConnectionAcceptor> acceptor_;
  std::atomic<bool> serving_{false};  // what /healthz reports (declared before http_, which reads it)
  std::unique_ptr<HttpEndpoint> http_;
  std::unique_ptr<HttpJsonService> http_json_;
  std::unique_ptr<HttpListener> http_api_;
  int port_ = 0, metrics_port_ = 0, http_port_ = 0;
  std::once_flag shutdown_once_;
  Lifecycle lifecycle_;
};

}  // namespace equidiff::server
