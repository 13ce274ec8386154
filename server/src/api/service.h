// The gRPC service (callback API). Handlers validate, build a Work and hand it to the
// scheduler; they never compute. Replies are sent from the scheduler's thread when the work
// finishes. Cancellation by the client sets the work's flag, checked between steps.
#pragma once

#include <atomic>
#include <string>

#include "equidiff/engine.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "ops/metrics.h"
#include "api/predictor.h"
#include "api/request_parser.h"
#include "scheduling/scheduler.h"

namespace equidiff::server {

// The limits GetModelInfo reports besides the parser's (Limits): those of the scheduler and
// the transports.
struct CallLimits {
  int max_request_rows = 0, max_stream_rows = 0, max_queue_size = 0, max_message_bytes = 0;
  int64_t max_queue_work = 0;
};

// The model itself (version, sha, metadata) comes from the ModelSlot at each call.
struct ServiceInfo {
  Limits limits;
  CallLimits call_limits;
  EngineFacts engine;
};

// Every method takes raw bytes and decodes them itself (wire_codec.h), so that a body that
// does not decode is INVALID_ARGUMENT with a message, not gRPC's bare UNIMPLEMENTED.
using RawEquiDiffService = v1::EquiDiff::WithRawCallbackMethod_Predict<
    v1::EquiDiff::WithRawCallbackMethod_PredictStream<v1::EquiDiff::WithRawCallbackMethod_GetModelInfo<v1::EquiDiff::Service>>>;

class EquiDiffService final : public RawEquiDiffService {
 public:
  // GetModelInfo and every call name the weights `model` holds at the time (reloads swap them).
  EquiDiffService(const ModelSlot* model, Scheduler* scheduler, Metrics* metrics, ServiceInfo info);
  // While false every call gets UNAVAILABLE (not ready / draining), over gRPC and HTTP alike.
  void SetServing(bool serving) { predictor_.SetServing(serving); }
  // The front door both transports call (predictor.h); the HTTP/JSON API shares this one.
  Predictor& predictor() { return predictor_; }
  // GetModelInfo's reply, for the weights serving now.
  v1::ModelInfo ModelInfoMessage() const;

  grpc::ServerUnaryReactor* Predict(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
                                    grpc::ByteBuffer* response) override;
  grpc::ServerWriteReactor<grpc::ByteBuffer>* PredictStream(grpc::CallbackServerContext* ctx,
                                                            const grpc::ByteBuffer* request) override;
  grpc::ServerUnaryReactor* GetModelInfo(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer* request,
                                         grpc::ByteBuffer* response) override;

 private:
  // Validation and deadline shared by both prediction methods.
  absl::StatusOr<std::shared_ptr<Work>> MakeWork(grpc::CallbackServerContext* ctx, const grpc::ByteBuffer& request,
                                                 RequestRecord* record);

  const ModelSlot* model_;
  Scheduler* scheduler_;
  Metrics* metrics_;
  const ServiceInfo info_;
  Predictor predictor_;
};

grpc::Status ToGrpc(const absl::Status& s);

}  // namespace equidiff::server
