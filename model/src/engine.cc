#include "equidiff/engine.h"

#include <deque>

#include "absl/strings/str_cat.h"
#include "equidiff/blas_threads.h"

namespace equidiff {

absl::StatusOr<std::unique_ptr<Engine>> Engine::Load(const std::string& path, const EngineOptions& options) {
  auto file = ReadSafetensors(path);
  if (!file.ok()) return file.status();
  auto engine = FromFile(std::move(*file), options);
  if (!engine.ok()) return absl::Status(engine.status().code(), absl::StrCat(path, ": ", engine.status().message()));
  return engine;
}

absl::StatusOr<std::unique_ptr<Engine>> Engine::FromFile(SafetensorsFile file, const EngineOptions& options) {
  SetBlasThreads(1);  // before the load-time tables' products; why: equidiff/blas_threads.h
  auto cfg_it = file.metadata.find("config");
  if (cfg_it == file.metadata.end())
    return absl::InvalidArgumentError("weights: __metadata__ has no 'config' entry");
  auto fmt = file.metadata.find("format_version");
  if (fmt == file.metadata.end() || fmt->second != "1")
    return absl::InvalidArgumentError("weights: __metadata__ 'format_version' must be \"1\"");
  auto cfg = ParseModelConfig(cfg_it->second);
  if (!cfg.ok()) return cfg.status();
  auto calibration = CalibrationFromMetadata(file.metadata);
  if (!calibration.ok()) return calibration.status();
  cfg->calibration = std::move(*calibration);
  auto params = BindModelParams(file, *cfg);
  if (!params.ok()) return params.status();
  auto engine = std::unique_ptr<Engine>(new Engine());
  engine->params_ = std::move(*params);
  const Precision precision = ResolvePrecision(options.precision);
  if (precision != Precision::kFp32)
    engine->bf16_ = Bf16DenoiserWeights::Pack(engine->params_, precision == Precision::kInt8);
  engine->metadata_ = std::move(file.metadata);
  return engine;
}

Precision Engine::precision() const {
  if (!bf16_) return Precision::kFp32;
  return bf16_->int8_blocks.empty() ? Precision::kBf16 : Precision::kInt8;
}

absl::StatusOr<Schedule> Engine::MakeSchedule(const SamplerSpec& spec) const {
  if (spec.kind == SamplerKind::kDdpm) return DdpmSchedule(config());
  return DdimSchedule(config(), spec.ddim_steps);
}

absl::StatusOr<SceneContext> Engine::Encode(const Scene& scene) const {
  if (auto s = ValidateScene(scene, config()); !s.ok()) return s;
  SceneContext ctx = EncodeScene(params_, scene);
  PackTokens(ctx);
  return ctx;
}

void Engine::PackTokens(SceneContext& ctx) const {
  if (bf16_) ctx.tokens_bf16 = PackSceneTokens(config(), ctx);
}

absl::StatusOr<std::vector<SceneContext>> Engine::EncodeTargets(const std::vector<std::vector<Point>>& agents,
                                                                const std::vector<TargetRef>& targets) const {
  const int n = static_cast<int>(agents.size());
  std::vector<Scene> scenes(targets.size());
  std::vector<int> slot(n, -1);  // agent -> position in the GRU batch
  std::vector<const std::vector<Point>*> tracks;
  auto use = [&](int a) {
    if (slot[a] < 0) {
      slot[a] = static_cast<int>(tracks.size());
      tracks.push_back(&agents[a]);
    }
  };
  for (size_t t = 0; t < targets.size(); ++t) {
    const TargetRef& ref = targets[t];
    if (ref.agent < 0 || ref.agent >= n)
      return absl::InvalidArgumentError(absl::StrCat("targets[", t, "].agent: ", ref.agent, " is not in 0 .. ", n - 1));
    scenes[t].target = agents[ref.agent];
    for (size_t j = 0; j < ref.neighbours.size(); ++j) {
      const int a = ref.neighbours[j];
      if (a < 0 || a >= n || a == ref.agent)
        return absl::InvalidArgumentError(absl::StrCat("targets[", t, "].neighbours[", j, "]: ", a,
                                                       " is not another agent's index"));
      scenes[t].neighbours.push_back(agents[a]);
    }
    if (auto s = ValidateScene(scenes[t], config()); !s.ok())
      return absl::InvalidArgumentError(absl::StrCat("targets[", t, "]: ", s.message()));
    use(ref.agent);
    for (int a : ref.neighbours) use(a);
  }
  const std::vector<AgentEncoding> encoded = EncodeAgents(params_, tracks);
  std::vector<SceneContext> out;
  out.reserve(targets.size());
  for (size_t t = 0; t < targets.size(); ++t) {
    std::vector<const AgentEncoding*> nbrs;
    for (int a : targets[t].neighbours) nbrs.push_back(&encoded[slot[a]]);
    out.push_back(AssembleContext(params_, scenes[t], encoded[slot[targets[t].agent]], nbrs));
    PackTokens(out.back());
  }
  return out;
}

absl::StatusOr<std::vector<JobResult>> Engine::Run(const std::vector<SampleJob>& jobs, int max_rows, int threads) const {
  if (max_rows < 1) return absl::InvalidArgumentError("max_rows must be >= 1");
  std::vector<SceneContext> contexts;
  std::vector<Schedule> schedules;
  std::vector<JobResult> results(jobs.size());
  std::deque<RowSpec> pending;
  contexts.reserve(jobs.size());
  schedules.reserve(jobs.size());
  for (size_t j = 0; j < jobs.size(); ++j) {
    if (jobs[j].num_samples < 1)
      return absl::InvalidArgumentError(absl::StrCat("jobs[", j, "].num_samples must be >= 1"));
    auto ctx = Encode(jobs[j].scene);
    if (!ctx.ok()) return absl::InvalidArgumentError(absl::StrCat("jobs[", j, "]: ", ctx.status().message()));
    auto sch = MakeSchedule(jobs[j].sampler);
    if (!sch.ok()) return absl::InvalidArgumentError(absl::StrCat("jobs[", j, "]: ", sch.status().message()));
    contexts.push_back(std::move(*ctx));
    schedules.push_back(std::move(*sch));
    results[j].samples.assign(jobs[j].num_samples, std::vector<Point>(config().future_len));
  }
  std::vector<Eigen::Matrix2f> frames(jobs.size());
  for (size_t j = 0; j < jobs.size(); ++j) {
    const Eigen::Matrix2f* rotation = nullptr;
    if (jobs[j].rotate_noise) {
      rotation = &jobs[j].noise_rotation;
    } else if (jobs[j].noise_frame == NoiseFrame::kTargetHeading) {
      frames[j] = TargetNoiseFrame(jobs[j].scene.target);
      rotation = &frames[j];
    }
    for (int i = 0; i < jobs[j].num_samples; ++i)
      pending.push_back({&contexts[j], &schedules[j], jobs[j].seed, static_cast<uint64_t>(i), rotation,
                         (static_cast<uint64_t>(j) << 32) | static_cast<uint64_t>(i)});
  }

  DiffusionBatch batch(params_, max_rows, threads, bf16_.get());
  while (!pending.empty() || batch.active() > 0) {
    while (!pending.empty() && !batch.full()) {
      batch.Add(pending.front());
      pending.pop_front();
    }
    batch.Step();
    batch.HarvestFinished([&](const RowSpec& row, std::vector<Point>&& traj) {
      results[row.tag >> 32].samples[row.tag & 0xffffffffu] = std::move(traj);
    });
  }
  return results;
}

}  // namespace equidiff
