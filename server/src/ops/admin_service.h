// equidiff.v1.Admin (proto/equidiff/v1/admin.proto): operators' calls, registered on the gRPC
// port only with --enable_admin_rpc (so TLS and mutual TLS apply). ReloadWeights runs
// ModelManager::Reload on the calling gRPC thread (it reads and checks the file: tens of
// milliseconds for the shipped weights) and answers with the weights now serving.
#pragma once

#include "equidiff/v1/admin.grpc.pb.h"
#include "ops/model_manager.h"

namespace equidiff::server {

class AdminService final : public v1::Admin::CallbackService {
 public:
  explicit AdminService(ModelManager* models) : models_(models) {}
  /// \see v1::Admin::CallbackService::ReloadWeights
  grpc::ServerUnaryReactor* ReloadWeights(grpc::CallbackServerContext* ctx, const v1::ReloadWeightsRequest* request,
                                          v1::ReloadWeightsReply* reply) override;

 private:
  ModelManager* models_;
};

}  // namespace equidiff::server
