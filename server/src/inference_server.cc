#include "inference_server.h"

#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "equidiff/file_sha256.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "httplib.h"
#include "spdlog/spdlog.h"

namespace equidiff::server {

absl::StatusOr<std::unique_ptr<InferenceServer>> InferenceServer::Start(const std::string& weights_path,
                                                                        ServerOptions options) {
  auto engine = Engine::Load(weights_path);
  if (!engine.ok()) return engine.status();
  auto sha = FileSha256(weights_path);
  if (!sha.ok()) return sha.status();
  if (options.scheduler.max_batch_rows < 1) return absl::InvalidArgumentError("--max_batch_rows must be >= 1");
  if (options.limits.max_samples < 1) return absl::InvalidArgumentError("--max_samples must be >= 1");

  std::unique_ptr<InferenceServer> s(new InferenceServer());
  s->engine_ = std::move(*engine);
  s->scheduler_ = std::make_unique<Scheduler>(*s->engine_, options.scheduler, &s->metrics_);
  ServiceInfo info;
  info.weights_sha256 = *sha;
  info.model_version = absl::StrCat(VariantName(s->engine_->config().variant), "-", sha->substr(0, 12));
  info.limits = options.limits;
  s->service_ = std::make_unique<EquiDiffService>(*s->engine_, s->scheduler_.get(), &s->metrics_, info);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options.address, grpc::InsecureServerCredentials(), &s->port_);
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.RegisterService(s->service_.get());
  s->server_ = builder.BuildAndStart();
  if (!s->server_ || s->port_ == 0)
    return absl::UnavailableError(absl::StrCat("cannot listen on ", options.address));
  s->server_->GetHealthCheckService()->SetServingStatus(true);
  s->service_->SetServing(true);

  if (!options.metrics_address.empty()) {
    std::vector<std::string> hp = absl::StrSplit(options.metrics_address, absl::MaxSplits(':', 1));
    if (hp.size() != 2) return absl::InvalidArgumentError("--metrics_address must be HOST:PORT");
    s->http_ = std::make_unique<httplib::Server>();
    Metrics* m = &s->metrics_;
    s->http_->Get("/metrics", [m](const httplib::Request&, httplib::Response& res) {
      res.set_content(m->Render(), "text/plain; version=0.0.4");
    });
    const int port = std::stoi(hp[1]);
    s->metrics_port_ = port == 0 ? s->http_->bind_to_any_port(hp[0]) : (s->http_->bind_to_port(hp[0], port) ? port : -1);
    if (s->metrics_port_ <= 0) return absl::UnavailableError(absl::StrCat("cannot listen on ", options.metrics_address));
    s->http_thread_ = std::thread([h = s->http_.get()] { h->listen_after_bind(); });
    // stop() is a no-op until the listen loop runs, so wait for it: otherwise a shutdown
    // right after start would leave the thread in accept() forever.
    for (int i = 0; i < 2000 && !s->http_->is_running(); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  spdlog::info("serving {} on port {} (model {}, {} compute threads, max {} rows per batch)", weights_path, s->port_,
               info.model_version, options.scheduler.compute_threads, options.scheduler.max_batch_rows);
  return s;
}

void InferenceServer::Shutdown(std::chrono::milliseconds grace) {
  std::call_once(shutdown_once_, [&] {
    spdlog::info("shutting down: draining for up to {} ms", grace.count());
    server_->GetHealthCheckService()->SetServingStatus(false);
    service_->SetServing(false);
    const auto deadline = scheduler_->clock().Now() + grace;
    const bool drained = scheduler_->Drain(deadline);
    if (!drained) spdlog::warn("drain deadline passed: remaining requests were cancelled");
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    if (http_) {
      http_->stop();
      http_thread_.join();
    }
    spdlog::info("shut down");
  });
}

InferenceServer::~InferenceServer() {
  if (server_) Shutdown(std::chrono::milliseconds(0));
  scheduler_.reset();  // joins compute threads before the engine goes
}

}  // namespace equidiff::server
