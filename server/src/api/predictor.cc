#include "api/predictor.h"

#include "absl/strings/str_cat.h"
#include "api/request_parser.h"
#include "api/response_builder.h"

namespace equidiff::server {
namespace {

std::string SamplerName(const SamplerSpec& s) {
  return s.kind == SamplerKind::kDdim ? absl::StrCat("ddim-", s.ddim_steps) : "ddpm";
}

}  // namespace

Predictor::Predictor(const ModelSlot* model, Scheduler* scheduler, Metrics* metrics, Limits limits)
    : model_(model), scheduler_(scheduler), metrics_(metrics), limits_(limits) {}

absl::StatusOr<std::shared_ptr<Work>> Predictor::Prepare(const v1::PredictRequest& request,
                                                         std::chrono::system_clock::time_point deadline) const {
  if (!serving_) return absl::UnavailableError("server is not serving (starting or shutting down)");
  const std::shared_ptr<const ServedModel> model = model_->Get();
  auto prepared = ParseRequest(request, model->engine->config(), limits_);
  if (!prepared.ok()) return prepared.status();
  auto work = std::make_shared<Work>();
  work->request = std::move(*prepared);
  work->engine = model->engine;
  work->model_version = model->model_version;
  if (deadline < std::chrono::system_clock::time_point::max() - std::chrono::hours(24 * 365))
    work->deadline = scheduler_->clock().Now() +
                     std::chrono::duration_cast<Clock::duration>(deadline - std::chrono::system_clock::now());
  return work;
}

absl::Status Predictor::Submit(const std::shared_ptr<Work>& work, Callbacks cb) const {
  const double dt = work->engine->config().dt;
  if (cb.on_snapshot) {
    // Asked twice: before the compute thread copies the states, and again when the snapshot is
    // to be pushed, since the reader may have fallen further behind while it waited.
    work->wants_snapshot = cb.wants_snapshot;
    work->on_snapshot = [wants = std::move(cb.wants_snapshot), push = std::move(cb.on_snapshot)](
                            const Work& w, int iteration, int next_k, const Work::States& states) {
      if (wants && !wants()) return;
      v1::PredictStreamResponse msg;
      BuildSnapshot(w, iteration, next_k, states, msg.mutable_snapshot());
      push(std::move(msg));
    };
  }
  work->on_done = [dt, done = std::move(cb.on_done)](const absl::Status& finished, Work& w) {
    absl::Status status = finished;
    v1::PredictResponse reply;
    if (status.ok()) status = BuildResponse(w, dt, w.model_version, &reply);  // INTERNAL if any number is not finite
    done(status, status.ok() ? &reply : nullptr);
  };
  if (auto s = scheduler_->Submit(work); !s.ok()) {
    work->on_done = nullptr;
    work->on_snapshot = nullptr;
    work->wants_snapshot = nullptr;
    return s;
  }
  return absl::OkStatus();
}

RequestRecord Predictor::Begin(std::string transport, std::string method, std::string peer,
                               const TraceContext& trace) const {
  RequestRecord r;
  r.transport = std::move(transport);
  r.method = std::move(method);
  r.peer = std::move(peer);
  r.model = model_version();
  r.trace_id = trace.trace_id;
  r.span_id = trace.span_id;
  r.parent_span_id = trace.parent_id;
  return r;
}

void Predictor::Describe(const v1::PredictRequest& request, RequestRecord* r) {
  r->targets = request.target_ids_size();
  r->samples = request.samples_per_target() > 0 ? request.samples_per_target() : 20;
  r->rows = r->targets * r->samples;
  r->sampler = request.sampler() == v1::SAMPLER_DDIM
                   ? absl::StrCat("ddim-", request.ddim_steps() > 0 ? request.ddim_steps() : 20)
                   : "ddpm";
}

void Predictor::Describe(const Work& w, RequestRecord* r) {
  r->targets = static_cast<int>(w.request.targets.size());
  r->samples = w.request.samples;
  r->rows = w.total_rows();
  r->sampler = SamplerName(w.request.sampler);
  r->queue_ms = w.queue_ms;
  r->context_ms = w.context_ms;
  r->diffusion_ms = w.diffusion_ms;
  r->total_ms = w.total_ms;
  if (!w.model_version.empty()) r->model = w.model_version;  // the weights it ran on
}

void Predictor::Finished(RequestRecord record, const std::string& code) const {
  metrics_->RequestFinished(code, record.method);
  if (!log_) return;
  record.code = code;
  record.time = std::chrono::system_clock::now();
  if (record.total_ms == 0)
    record.total_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - record.start).count();
  log_->Add(std::move(record));
}

void Predictor::Finished(RequestRecord record, const absl::Status& status) const {
  Finished(std::move(record), absl::StatusCodeToString(status.code()));
}

}  // namespace equidiff::server
