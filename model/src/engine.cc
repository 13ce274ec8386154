#include "equidiff/engine.h"

#include <deque>

#include "absl/strings/str_cat.h"
#include "equidiff/blas_threads.h"
#include "equidiff/scene_frame.h"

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
  engine->world_frame_ = options.world_frame;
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
  if (world_frame_) {
    SceneContext ctx = EncodeScene(params_, scene);
    PackTokens(ctx);
    return ctx;
  }
  const SceneFrame frame = SceneFrame::Of(scene);
  SceneContext ctx = EncodeScene(params_, frame.ToLocal(scene));
  ctx.frame = frame;
  PackTokens(ctx);
  return ctx;
}

void Engine::PackTokens(SceneContext& ctx) const {
  if (bf16_) ctx.tokens_bf16 = PackSceneTokens(config(), ctx);
}

absl::StatusOr<std::vector<SceneContext>> Engine::EncodeTargets(const std::vector<std::vector<Point>>& agents,
                                                                const std::vector<TargetRef>& targets) const {
  const int n = static_cast<int>(agents.size());
  // Each target's scene in its own compute frame (scene_frame.h), so its samples depend neither on
  // the caller's frame nor on which other targets share the request.
  std::vector<Scene> scenes(targets.size());
  std::vector<SceneFrame> frames(targets.size());
  for (size_t t = 0; t < targets.size(); ++t) {
    const TargetRef& ref = targets[t];
    if (ref.agent < 0 || ref.agent >= n)
      return absl::InvalidArgumentError(absl::StrCat("targets[", t, "].agent: ", ref.agent, " is not in 0 .. ", n - 1));
    Scene world{agents[ref.agent], {}};
    for (size_t j = 0; j < ref.neighbours.size(); ++j) {
      const int a = ref.neighbours[j];
      if (a < 0 || a >= n || a == ref.agent)
        return absl::InvalidArgumentError(absl::StrCat("targets[", t, "].neighbours[", j, "]: ", a,
                                                       " is not another agent's index"));
      world.neighbours.push_back(agents[a]);
    }
    if (auto s = ValidateScene(world, config()); !s.ok())
      return absl::InvalidArgumentError(absl::StrCat("targets[", t, "]: ", s.message()));
    if (world_frame_) {
      scenes[t] = std::move(world);
      continue;
    }
    frames[t] = SceneFrame::Of(world);
    scenes[t] = frames[t].ToLocal(world);
  }
  // Every track of every scene in one GRU batch: its fixed-order products give each track the
  // bits it would get alone.
  std::vector<const std::vector<Point>*> tracks;
  std::vector<size_t> first(targets.size());
  for (size_t t = 0; t < scenes.size(); ++t) {
    first[t] = tracks.size();
    tracks.push_back(&scenes[t].target);
    for (const auto& nb : scenes[t].neighbours) tracks.push_back(&nb);
  }
  const std::vector<AgentEncoding> encoded = EncodeAgents(params_, tracks);
  std::vector<SceneContext> out;
  out.reserve(targets.size());
  for (size_t t = 0; t < scenes.size(); ++t) {
    std::vector<const AgentEncoding*> nbrs;
    for (size_t j = 0; j < scenes[t].neighbours.size(); ++j) nbrs.push_back(&encoded[first[t] + 1 + j]);
    out.push_back(AssembleContext(params_, scenes[t], encoded[first[t]], nbrs));
    out.back().frame = frames[t];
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
  // Each job's noise rotation into its compute frame (scene_frame.h): the target's heading frame
  // as read there, or a world-frame draw (z -> z R for an explicit R) turned into that frame.
  std::vector<Eigen::Matrix2f> frames(jobs.size());
  for (size_t j = 0; j < jobs.size(); ++j) {
    const SceneFrame& f = contexts[j].frame;
    Eigen::Matrix2f world_to_local;  // row vectors: z_local = z_world W
    world_to_local << static_cast<float>(f.cos), static_cast<float>(-f.sin), static_cast<float>(f.sin),
        static_cast<float>(f.cos);
    if (jobs[j].rotate_noise) frames[j] = jobs[j].noise_rotation * world_to_local;
    else if (jobs[j].noise_frame == NoiseFrame::kTargetHeading) frames[j] = contexts[j].noise_frame;
    else frames[j] = world_to_local;
    const Eigen::Matrix2f* rotation = &frames[j];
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
