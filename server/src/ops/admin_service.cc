#include "ops/admin_service.h"

#include "spdlog/spdlog.h"

namespace equidiff::server {

grpc::ServerUnaryReactor* AdminService::ReloadWeights(grpc::CallbackServerContext* ctx,
                                                      const v1::ReloadWeightsRequest* request,
                                                      v1::ReloadWeightsReply* reply) {
  auto* reactor = ctx->DefaultReactor();
  spdlog::info("ReloadWeights from {}: '{}'", ctx->peer(), request->path());
  auto r = models_->Reload(request->path(), request->expected_sha256());
  if (!r.ok()) {
    reactor->Finish(grpc::Status(static_cast<grpc::StatusCode>(r.status().code()), std::string(r.status().message())));
    return reactor;
  }
  reply->set_model_version(r->now->model_version);
  reply->set_weights_sha256(r->now->weights_sha256);
  reply->set_previous_model_version(r->previous->model_version);
  reply->set_path(r->now->path);
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace equidiff::server
