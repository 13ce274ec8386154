#include "ops/inference_server.h"

#include <unistd.h>

#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "equidiff/file_sha256.h"
#include "equidiff/kernel_isa.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/health_check_service_interface.h"
#include "ops/cpu_budget.h"
#include "transport/listen_address.h"
#include "spdlog/spdlog.h"

namespace equidiff::server {
namespace {

// Health answers for the whole server ("") and for the service by its full name, which is
// what grpc_health_probe -service and Kubernetes' gRPC probe with a service field ask for.
void SetHealth(grpc::Server& server, bool serving) {
  auto* health = server.GetHealthCheckService();
  health->SetServingStatus(serving);
  health->SetServingStatus(v1::EquiDiff::service_full_name(), serving);
}

// Sets the scheduler's thread counts from compute_threads and step_threads, each 0 read as
// "from the CPUs this process may use".
absl::Status ResolveThreads(ServerOptions* o) {
  if (o->compute_threads < 0 || o->step_threads < 0) {
    return absl::InvalidArgumentError(absl::StrCat("--compute_threads ", o->compute_threads, " --step_threads ",
                                                   o->step_threads, ": expected 0 (automatic) or a positive count"));
  }
  const CpuBudget budget = ReadCpuBudget();
  const ThreadSplit split = DefaultThreadSplit(budget.usable);
  o->scheduler.compute_threads = o->compute_threads > 0 ? o->compute_threads : split.compute_threads;
  o->scheduler.step_threads = o->step_threads > 0 ? o->step_threads : split.step_threads;
  spdlog::info("{}: --compute_threads {}{} x --step_threads {}{}", Describe(budget), o->scheduler.compute_threads,
               o->compute_threads > 0 ? "" : " (auto)", o->scheduler.step_threads,
               o->step_threads > 0 ? "" : " (auto)");
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::unique_ptr<InferenceServer>> InferenceServer::Start(const std::string& weights_path,
                                                                        ServerOptions options) {
  std::unique_ptr<InferenceServer> s(new InferenceServer());
  // Validates the file completely (model_manager.h): the server does not start on a bad one.
  auto models = ModelManager::Create(weights_path, {options.precision}, &s->metrics_);
  if (!models.ok()) return models.status();
  if (options.scheduler.max_batch_rows < 1) return absl::InvalidArgumentError("--max_batch_rows must be >= 1");
  if (options.limits.max_samples < 1) return absl::InvalidArgumentError("--max_samples must be >= 1");
  if (auto st = ResolveThreads(&options); !st.ok()) return st;
  s->models_ = std::move(*models);
  const auto model = s->models_->current();
  spdlog::info("precision {} (requested {}), {} kernels", PrecisionName(model->engine->precision()),
               PrecisionName(options.precision), KernelIsaName(SelectedKernelIsa()));
  s->scheduler_ = std::make_unique<Scheduler>(options.scheduler, &s->metrics_);
  ServiceInfo info;
  info.limits = options.limits;
  info.call_limits = {options.scheduler.max_request_rows, options.scheduler.max_batch_rows,
                      options.scheduler.max_queue_size, options.max_message_bytes, options.scheduler.max_queue_work};
  info.engine = {PrecisionName(model->engine->precision()), KernelIsaName(SelectedKernelIsa()),
                 options.scheduler.compute_threads, options.scheduler.step_threads};
  s->metrics_.SetEngineFacts(info.engine);
  s->service_ = std::make_unique<EquiDiffService>(s->models_->slot(), s->scheduler_.get(), &s->metrics_, info);

  auto credentials = MakeServerCredentials(options.tls);
  if (!credentials.ok()) return credentials.status();
  auto address = ParseHostPort(options.address, "--address");
  if (!address.ok()) return address.status();
  auto listen_fd = BindListener(*address, "--address");
  if (!listen_fd.ok()) return listen_fd.status();
  s->port_ = BoundPort(*listen_fd);
  if (!options.metrics_address.empty()) {
    auto http = HttpEndpoint::Start(options.metrics_address, &s->metrics_, [p = s.get()] { return p->serving_.load(); });
    if (!http.ok()) {
      close(*listen_fd);
      return http.status();
    }
    s->http_ = std::move(*http);
    s->metrics_port_ = s->http_->port();
  }
  if (auto st = s->StartHttpApiAndLog(options); !st.ok()) {
    close(*listen_fd);
    return st;
  }

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  auto grpc_side = builder.experimental().AddExternalConnectionAcceptor(
      grpc::ServerBuilder::experimental_type::ExternalConnectionType::FROM_FD, *credentials);
  builder.SetMaxReceiveMessageSize(options.max_message_bytes);
  builder.RegisterService(s->service_.get());
  if (options.enable_admin_rpc) {
    s->admin_ = std::make_unique<AdminService>(s->models_.get());
    builder.RegisterService(s->admin_.get());
  }
  s->acceptor_ = std::make_unique<ConnectionAcceptor>(*listen_fd, std::move(grpc_side));
  s->server_ = builder.BuildAndStart();
  if (!s->server_) return absl::UnavailableError(absl::StrCat("--address ", options.address, ": gRPC did not start"));
  s->acceptor_->Start();
  SetHealth(*s->server_, true);
  s->service_->SetServing(true);
  s->serving_ = true;
  s->lifecycle_.MoveTo(Lifecycle::State::kServing);
  spdlog::info("serving {} on port {} ({}; model {}, {} compute threads, max {} rows per batch{})", weights_path,
               s->port_, DescribeTransport(options.tls), model->model_version, options.scheduler.compute_threads,
               options.scheduler.max_batch_rows, options.enable_admin_rpc ? "; admin RPC on" : "");
  return s;
}

void InferenceServer::Shutdown(std::chrono::milliseconds grace, std::chrono::milliseconds lame_duck) {
  std::call_once(shutdown_once_, [&] {
    serving_ = false;
    SetHealth(*server_, false);
    if (lame_duck.count() > 0) {
      lifecycle_.MoveTo(Lifecycle::State::kLameDuck, "health NOT_SERVING, calls still served");
      const bool cut = lifecycle_.WaitOutLameDuck(lame_duck);
      lifecycle_.MoveTo(Lifecycle::State::kDraining, cut ? "lame duck cut short by a second signal" : "lame duck over");
      spdlog::info("shutting down: GOAWAY, draining for up to {} ms", grace.count());
      acceptor_->Stop();
      // Sends GOAWAY and waits for the running calls; at the deadline gRPC cancels what is left
      // (the scheduler drops the cancelled rows at its next step) and waits for it to end.
      server_->Shutdown(std::chrono::system_clock::now() + grace);
      service_->SetServing(false);
      scheduler_->Drain(scheduler_->clock().Now());
      http_.reset();
      lifecycle_.MoveTo(Lifecycle::State::kStopped);
      return;
    }
    lifecycle_.MoveTo(Lifecycle::State::kDraining, "--lame_duck_seconds 0: new calls refused");
    spdlog::info("shutting down: draining for up to {} ms", grace.count());
    service_->SetServing(false);
    const auto deadline = scheduler_->clock().Now() + grace;
    const bool drained = scheduler_->Drain(deadline);
    if (!drained) spdlog::warn("drain deadline passed: remaining requests were cancelled");
    acceptor_->Stop();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
    http_.reset();
    lifecycle_.MoveTo(Lifecycle::State::kStopped);
  });
}

InferenceServer::~InferenceServer() {
  if (server_) Shutdown(std::chrono::milliseconds(0));
  http_api_.reset();  // its handlers wait on the scheduler's calls: stopped before it
  scheduler_.reset();  // joins the compute threads (their batches hold engines) before the models go
}

// The request log (--request_log) and the HTTP/JSON API (--http_address), both off when empty.
absl::Status InferenceServer::StartHttpApiAndLog(const ServerOptions& options) {
  if (!options.request_log.empty()) {
    auto log = RequestLog::Open(options.request_log, &metrics_);
    if (!log.ok()) return log.status();
    request_log_ = std::move(*log);
    service_->predictor().SetRequestLog(request_log_.get());
  }
  if (options.http_address.empty()) return absl::OkStatus();
  http_json_ = std::make_unique<HttpJsonService>(
      &service_->predictor(), [svc = service_.get()] { return svc->ModelInfoMessage(); },
      [this] { return serving_.load(); });
  HttpListenerOptions h;
  h.address = options.http_address;
  h.tls = options.tls;
  h.max_body_bytes = static_cast<size_t>(options.max_message_bytes);
  h.timeout_seconds = options.http_timeout_seconds;
  h.threads = options.http_threads;
  h.web_dir = options.web_dir;
  auto api = StartHttpApi(std::move(h), http_json_.get(), &metrics_);
  if (!api.ok()) return api.status();
  http_api_ = std::move(*api);
  http_port_ = http_api_->port();
  spdlog::info("HTTP/JSON API on port {} ({}{}{})", http_port_, DescribeTransport(options.tls),
               options.web_dir.empty() ? "" : "; web page from ", options.web_dir);
  return absl::OkStatus();
}

}  // namespace equidiff::server
