#include "api/service.h"

#include <algorithm>
#include <deque>
#include <mutex>

#include "nlohmann/json.hpp"
#include "api/response_builder.h"
#include "spdlog/spdlog.h"
#include "api/wire_codec.h"

namespace equidiff::server {

grpc::Status ToGrpc(const absl::Status& s) {
  return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
}

namespace {

std::string CodeName(const absl::Status& s) { return absl::StatusCodeToString(s.code()); }

// The caller's W3C traceparent taken up (or a fresh trace) and echoed in the initial metadata
// with this call's span id; the record for the request log.
RequestRecord BeginCall(const Predictor& predictor, grpc::CallbackServerContext* ctx, const char* method) {
  const auto& md = ctx->client_metadata();
  auto it = md.find("traceparent");
  const TraceContext trace =
      TraceFromHeader(it == md.end() ? std::string_view() : std::string_view(it->second.data(), it->second.size()));
  ctx->AddInitialMetadata("traceparent", trace.Header());
  std::string peer = ctx->peer();  // "ipv4:127.0.0.1:5000", "ipv6:[::1]:5000"
  for (const char* prefix : {"ipv4:", "ipv6:"})
    if (peer.rfind(prefix, 0) == 0) peer = peer.substr(5);
  return predictor.Begin("grpc", method, std::move(peer), trace);
}

// Why gRPC cancelled a call: its deadline, or the client. The client's timer fires at its own
// deadline, which is earlier than ours by the time the call took to arrive (tens of ms on a
// loaded host), so a cancel within the last tenth of the call's timeout (20 ms .. 1 s) counts
// as the deadline.
bool DeadlinePassed(grpc::CallbackServerContext* ctx, std::chrono::system_clock::time_point accepted) {
  const auto timeout = ctx->deadline() - accepted;
  const auto slack = std::clamp<std::chrono::system_clock::duration>(timeout / 10, kDeadlineSlack, std::chrono::seconds(1));
  return std::chrono::system_clock::now() + slack >= ctx->deadline();
}

// A cancel that counts as the deadline: the work learns how far ahead of ours the client's ran.
void MarkDeadlinePassed(grpc::CallbackServerContext* ctx, Work& work) {
  work.client_deadline_lead_s = std::chrono::duration<double>(ctx->deadline() - std::chrono::system_clock::now()).count();
  work.deadline_passed = true;
}

class PredictReactor final : public grpc::ServerUnaryReactor {
 public:
  explicit PredictReactor(grpc::CallbackServerContext* ctx) : ctx_(ctx) {}
  void OnCancel() override {
    if (!work) return;
    if (DeadlinePassed(ctx_, accepted_)) MarkDeadlinePassed(ctx_, *work);
    work->cancelled = true;
  }
  void OnDone() override { delete this; }
  std::shared_ptr<Work> work;
  RequestRecord record;

 private:
  grpc::CallbackServerContext* ctx_;
  const std::chrono::system_clock::time_point accepted_ = std::chrono::system_clock::now();
};

// Serialises writes (gRPC allows one outstanding write per stream) and bounds what a slow or
// absent reader costs: snapshots wait behind the message being written only while they hold
// under kMaxPendingSnapshotBytes; later ones are skipped until the client catches up. The
// final result always goes.
// The call is counted when it ends, by what the client got: a stream nobody read to the end
// is DEADLINE_EXCEEDED or CANCELLED, not OK.
class StreamReactor final : public grpc::ServerWriteReactor<grpc::ByteBuffer> {
 public:
  static constexpr int64_t kMaxPendingSnapshotBytes = 4 << 20;
  StreamReactor(grpc::CallbackServerContext* ctx, Metrics* metrics, const Predictor* predictor)
      : ctx_(ctx), metrics_(metrics), predictor_(predictor) {}
  // False when the client is too far behind for another snapshot (it is then skipped).
  bool WantsSnapshot() {
    std::lock_guard<std::mutex> l(mu_);
    if (broken_ || pending_snapshot_bytes_ < kMaxPendingSnapshotBytes) return !broken_;
    metrics_->StreamSnapshotDropped();
    return false;
  }
  void Push(const v1::PredictStreamResponse& msg) {
    grpc::ByteBuffer bytes = EncodeReply(msg);
    std::lock_guard<std::mutex> l(mu_);
    if (broken_) return;
    if (msg.has_snapshot()) pending_snapshot_bytes_ += bytes.Length();
    Buffered(static_cast<int64_t>(bytes.Length()));
    pending_.push_back({std::move(bytes), msg.has_snapshot()});
    if (!writing_) Next();
  }
  void Close(const grpc::Status& s) {
    std::lock_guard<std::mutex> l(mu_);
    finish_ = s;
    closing_ = true;
    if (!writing_) Next();
  }
  void OnWriteDone(bool ok) override {
    std::lock_guard<std::mutex> l(mu_);
    writing_ = false;
    Buffered(-static_cast<int64_t>(current_.Length()));
    current_.Clear();
    if (!ok) {  // the client went away: stop writing, let the scheduler drop the rows
      broken_ = true;
      for (const auto& m : pending_) Buffered(-static_cast<int64_t>(m.bytes.Length()));
      pending_.clear();
      pending_snapshot_bytes_ = 0;
      if (work) work->cancelled = true;
    }
    Next();
  }
  void OnCancel() override {
    std::lock_guard<std::mutex> l(mu_);
    cancelled_ = true;
    deadline_ = DeadlinePassed(ctx_, accepted_);
    if (!work) return;
    if (deadline_) MarkDeadlinePassed(ctx_, *work);
    work->cancelled = true;
  }
  void OnDone() override {
    const std::string code = !cancelled_ ? absl::StatusCodeToString(static_cast<absl::StatusCode>(finish_.error_code()))
                             : deadline_ ? "DEADLINE_EXCEEDED"
                                         : "CANCELLED";
    if (work) Predictor::Describe(*work, &record);
    predictor_->Finished(std::move(record), code);
    metrics_->AddStreamBufferedBytes(-buffered_);
    delete this;
  }
  std::shared_ptr<Work> work;
  RequestRecord record;

 private:
  struct Message {
    grpc::ByteBuffer bytes;
    bool snapshot;
  };
  void Buffered(int64_t delta) {  // mu_ held
    buffered_ += delta;
    metrics_->AddStreamBufferedBytes(delta);
  }
  void Next() {  // mu_ held
    if (!pending_.empty()) {
      current_ = std::move(pending_.front().bytes);
      if (pending_.front().snapshot) pending_snapshot_bytes_ -= current_.Length();
      pending_.pop_front();
      writing_ = true;
      StartWrite(&current_);
    } else if (closing_ && !finished_) {
      finished_ = true;
      Finish(finish_);
    }
  }
  grpc::CallbackServerContext* ctx_;
  const std::chrono::system_clock::time_point accepted_ = std::chrono::system_clock::now();
  Metrics* metrics_;
  const Predictor* predictor_;
  std::mutex mu_;
  std::deque<Message> pending_;
  grpc::ByteBuffer current_;
  int64_t pending_snapshot_bytes_ = 0;
  int64_t buffered_ = 0;  // this stream's part of equidiff_stream_buffered_bytes
  bool writing_ = false, closing_ = false, finished_ = false, broken_ = false, cancelled_ = false, deadline_ = false;
  grpc::Status finish_;
};

}  // namespace

EquiDiffService::EquiDiffService(const ModelSlot* model, Scheduler* scheduler, Metrics* metrics, ServiceInfo info)
    : model_(model), scheduler_(scheduler), metrics_(metrics), info_(std::move(info)),
      predictor_(model, scheduler, metrics, info_.limits) {}

absl::StatusOr<std::shared_ptr<Work>> EquiDiffService::MakeWork(grpc::CallbackServerContext* ctx,
                                                                const grpc::ByteBuffer& bytes, RequestRecord* record) {
  if (!predictor_.serving()) return absl::UnavailableError("server is not serving (starting or shutting down)");
  v1::PredictRequest request;
  if (auto s = DecodeRequest(bytes, &request); !s.ok()) return s;
  Predictor::Describe(request, record);
  return predictor_.Prepare(request, ctx->deadline());
}

grpc::ServerUnaryReactor* EquiDiffService::Predict(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
                                                   grpc::ByteBuffer* response) {
  auto* reactor = new PredictReactor(ctx);
  reactor->record = BeginCall(predictor_, ctx, "Predict");
  auto work = MakeWork(ctx, *request, &reactor->record);
  if (!work.ok()) {
    predictor_.Finished(std::move(reactor->record), work.status());
    spdlog::debug("Predict rejected: {}", work.status().ToString());
    reactor->Finish(ToGrpc(work.status()));
    return reactor;
  }
  reactor->work = *work;
  Predictor::Callbacks cb;
  cb.on_done = [this, reactor, response](const absl::Status& status, v1::PredictResponse* reply) {
    if (reply) *response = EncodeReply(*reply);
    const Work& w = *reactor->work;
    spdlog::debug("Predict {} targets x {} samples: {} (queue {:.1f} ms, diffusion {:.1f} ms)", w.request.targets.size(),
                  w.request.samples, CodeName(status), w.queue_ms, w.diffusion_ms);
    Predictor::Describe(w, &reactor->record);
    predictor_.Finished(std::move(reactor->record), status);
    reactor->Finish(ToGrpc(status));
  };
  if (auto s = predictor_.Submit(*work, std::move(cb)); !s.ok()) {
    predictor_.Finished(std::move(reactor->record), s);
    reactor->Finish(ToGrpc(s));
  }
  return reactor;
}

grpc::ServerWriteReactor<grpc::ByteBuffer>* EquiDiffService::PredictStream(grpc::CallbackServerContext* ctx,
                                                                           const grpc::ByteBuffer* request) {
  auto* reactor = new StreamReactor(ctx, metrics_, &predictor_);  // counts and logs the call when it ends
  reactor->record = BeginCall(predictor_, ctx, "PredictStream");
  auto work = MakeWork(ctx, *request, &reactor->record);
  if (!work.ok()) {
    reactor->Close(ToGrpc(work.status()));
    return reactor;
  }
  Predictor::Callbacks cb;
  cb.wants_snapshot = [reactor] { return reactor->WantsSnapshot(); };
  cb.on_snapshot = [reactor](v1::PredictStreamResponse&& msg) { reactor->Push(msg); };
  cb.on_done = [reactor](const absl::Status& status, v1::PredictResponse* reply) {
    if (reply) {
      v1::PredictStreamResponse msg;
      msg.mutable_result()->Swap(reply);
      reactor->Push(msg);
    }
    reactor->Close(ToGrpc(status));
  };
  reactor->work = *work;
  if (auto s = predictor_.Submit(*work, std::move(cb)); !s.ok()) reactor->Close(ToGrpc(s));
  return reactor;
}

grpc::ServerUnaryReactor* EquiDiffService::GetModelInfo(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
                                                        grpc::ByteBuffer* reply) {
  auto* reactor = ctx->DefaultReactor();
  RequestRecord record = BeginCall(predictor_, ctx, "GetModelInfo");
  v1::GetModelInfoRequest decoded;
  if (auto s = DecodeRequest(*request, &decoded); !s.ok()) {
    predictor_.Finished(std::move(record), s);
    reactor->Finish(ToGrpc(s));
    return reactor;
  }
  *reply = EncodeReply(ModelInfoMessage());
  predictor_.Finished(std::move(record), "OK");
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

v1::ModelInfo EquiDiffService::ModelInfoMessage() const {
  v1::ModelInfo info;
  v1::ModelInfo* response = &info;
  const std::shared_ptr<const ServedModel> model = model_->Get();
  const Engine& engine = *model->engine;
  const auto& meta = engine.metadata();
  auto get = [&](const char* key) {
    auto it = meta.find(key);
    return it == meta.end() ? std::string() : it->second;
  };
  response->set_model_version(model->model_version);
  response->set_config_json(get("config"));
  response->set_weights_sha256(model->weights_sha256);
  nlohmann::json training = nlohmann::json::object();
  for (const char* k : {"training_data", "training_steps", "training_wall_minutes", "git_commit"})
    if (!get(k).empty()) training[k] = get(k);
  response->set_training_summary(training.dump());
  response->set_evaluation_summary(get("evaluation_summary"));
  response->set_max_samples(info_.limits.max_samples);
  response->set_max_agents(info_.limits.max_agents);
  response->set_max_request_rows(info_.call_limits.max_request_rows);
  response->set_max_stream_rows(info_.call_limits.max_stream_rows);
  response->set_max_queue_work(info_.call_limits.max_queue_work);
  response->set_max_queue_size(info_.call_limits.max_queue_size);
  response->set_max_message_bytes(info_.call_limits.max_message_bytes);
  response->set_precision(info_.engine.precision);
  response->set_kernel_isa(info_.engine.kernel_isa);
  response->set_compute_threads(info_.engine.compute_threads);
  response->set_step_threads(info_.engine.step_threads);
  if (!engine.config().calibration.horizons_s.empty())
    response->set_calibration_json(CalibrationJson(engine.config().calibration));
  return info;
}

}  // namespace equidiff::server
