#include "ops/model_manager.h"

#include <openssl/evp.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "equidiff/config.h"
#include "equidiff/safetensors.h"
#include "nlohmann/json.hpp"
#include "spdlog/spdlog.h"

namespace equidiff::server {
namespace {

absl::Status Refuse(const std::string& path, absl::string_view why) {
  // Messages from the reader and the engine often start with the path already.
  if (absl::StartsWith(why, path)) return absl::FailedPreconditionError(why);
  return absl::FailedPreconditionError(absl::StrCat(path, ": ", why));
}

std::string Sha256Hex(const std::string& bytes) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int n = 0;
  EVP_Digest(bytes.data(), bytes.size(), digest, &n, EVP_sha256(), nullptr);
  static const char* hex = "0123456789abcdef";
  std::string out;
  for (unsigned int i = 0; i < n; ++i) {
    out += hex[digest[i] >> 4];
    out += hex[digest[i] & 15];
  }
  return out;
}

bool IsSha256Hex(const std::string& s) {
  if (s.size() != 64) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

// The "sha256" a sidecar <stem>.json next to the weights promises, if it has one ("" if none).
absl::StatusOr<std::string> SidecarSha256(const std::string& path) {
  std::filesystem::path sidecar(path);
  sidecar.replace_extension(".json");
  std::ifstream in(sidecar);
  if (!in) return std::string();
  const auto j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object())
    return absl::FailedPreconditionError(absl::StrCat(sidecar.string(), ": sidecar is not a JSON object"));
  auto it = j.find("sha256");
  if (it == j.end() || !it->is_string()) return std::string();
  return it->get<std::string>();
}

}  // namespace

const char* StateName(ModelManager::State s) { return s == ModelManager::State::kServing ? "SERVING" : "LOADING"; }

absl::StatusOr<std::shared_ptr<const ServedModel>> ModelManager::LoadAndValidate(const std::string& path,
                                                                                 const EngineOptions& options,
                                                                                 const std::string& expected_sha256) {
  if (!expected_sha256.empty() && !IsSha256Hex(expected_sha256))
    return absl::InvalidArgumentError(
        absl::StrCat("expected_sha256 '", expected_sha256, "': expected 64 lowercase hex digits"));
  // One read: the checksum, the checks and the engine all see the same bytes, even if the file
  // is replaced meanwhile.
  std::ifstream in(path, std::ios::binary);
  if (!in) return Refuse(path, "cannot open weights file");
  std::ostringstream buf;
  buf << in.rdbuf();
  if (in.bad()) return Refuse(path, "read error");
  const std::string bytes = buf.str();
  const std::string sha = Sha256Hex(bytes);
  if (!expected_sha256.empty() && sha != expected_sha256)
    return Refuse(path, absl::StrCat("SHA-256 is ", sha, ", expected ", expected_sha256));
  auto sidecar = SidecarSha256(path);
  if (!sidecar.ok()) return Refuse(path, sidecar.status().message());
  if (!sidecar->empty() && *sidecar != sha)
    return Refuse(path, absl::StrCat("SHA-256 is ", sha, ", its sidecar .json says ", *sidecar));
  auto file = ParseSafetensors(bytes, path);  // header, dtypes, shapes against byte counts, offsets
  if (!file.ok()) return Refuse(path, file.status().message());
  for (const auto& [name, tensor] : file->tensors)
    for (int64_t i = 0; i < tensor.numel(); ++i)
      if (!std::isfinite(tensor.values[i]))
        return Refuse(path, absl::StrCat("tensor '", name, "' ", ShapeString(tensor.shape), " holds a non-finite value (",
                                         tensor.values[i], ") at flat index ", i));
  auto engine = Engine::FromFile(std::move(*file), options);  // config and every tensor's shape
  if (!engine.ok()) return Refuse(path, engine.status().message());
  auto model = std::make_shared<ServedModel>();
  model->model_version = absl::StrCat(VariantName((*engine)->config().variant), "-", sha.substr(0, 12));
  model->engine = std::shared_ptr<const Engine>(std::move(*engine));
  model->weights_sha256 = sha;
  model->path = path;
  return std::shared_ptr<const ServedModel>(std::move(model));
}

absl::StatusOr<std::unique_ptr<ModelManager>> ModelManager::Create(std::string path, EngineOptions options,
                                                                   Metrics* metrics) {
  auto model = LoadAndValidate(path, options);
  if (!model.ok()) return model.status();
  std::unique_ptr<ModelManager> m(new ModelManager(std::move(path), options, metrics));
  metrics->SetModel((*model)->model_version, (*model)->weights_sha256);
  m->slot_.Set(std::move(*model));
  return m;
}

ModelManager::State ModelManager::state() const {
  absl::MutexLock l(&state_mu_);
  return state_;
}

void ModelManager::SetState(State s) {
  absl::MutexLock l(&state_mu_);
  state_ = s;
}

absl::StatusOr<ModelManager::Reloaded> ModelManager::Reload(const std::string& requested,
                                                            const std::string& expected_sha256) {
  absl::MutexLock reload(&reload_mu_);
  const std::string path = requested.empty() ? startup_path_ : requested;
  Reloaded r;
  r.previous = slot_.Get();
  SetState(State::kLoading);
  spdlog::info("reloading weights from {} (serving {} meanwhile)", path, r.previous->model_version);
  auto model = LoadAndValidate(path, options_, expected_sha256);
  if (!model.ok()) {
    SetState(State::kServing);
    metrics_->ModelReloaded(false);
    const absl::Status s(model.status().code(),
                         absl::StrCat("reload refused, still serving ", r.previous->model_version, ": ",
                                      model.status().message()));
    spdlog::error("{}", std::string(s.message()));
    return s;
  }
  r.now = *model;
  metrics_->SetModel(r.now->model_version, r.now->weights_sha256);
  slot_.Set(std::move(*model));  // new calls use it from here on
  SetState(State::kServing);
  metrics_->ModelReloaded(true);
  spdlog::info("weights reloaded: serving {} (sha256 {}) from {}; was {}; running calls finish on theirs",
               r.now->model_version, r.now->weights_sha256, path, r.previous->model_version);
  return r;
}

}  // namespace equidiff::server
