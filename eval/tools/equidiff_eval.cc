// equidiff_eval: evaluates a weights file on a dataset file with the C++ engine (the code path
// the server runs): every metric of docs/evaluation.md for EquiDiff and the two constant-velocity
// baselines on the same samples; --rotate turns every scene (and its noise) by a random angle
// about the target. Writes JSON and a markdown table; shows progress.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/strings/str_format.h"
#include "equidiff/calibration.h"
#include "equidiff/data/dataset_io.h"
#include "equidiff/engine.h"
#include "equidiff/eval/metrics.h"
#include "equidiff/eval/scene_errors.h"

ABSL_FLAG(std::string, weights, "", "weights file (safetensors)");
ABSL_FLAG(std::string, data, "", "dataset file (build_dataset output)");
ABSL_FLAG(int, max_scenes, 1000, "evaluate this many scenes, evenly spread over the file (0 = all)");
ABSL_FLAG(int, samples, 20, "samples per scene");
ABSL_FLAG(std::string, sampler, "ddpm", "ddpm or ddim");
ABSL_FLAG(int, ddim_steps, 20, "with --sampler ddim: sampler steps, 2 .. 200");
ABSL_FLAG(uint64_t, seed, 1, "scene i uses noise streams (seed + i, sample)");
ABSL_FLAG(bool, rotate, false, "rotate every scene and its noise by a random angle about the target");
ABSL_FLAG(int, threads, 2, "engine threads");
ABSL_FLAG(std::string, json, "", "write the results as JSON here");
ABSL_FLAG(std::string, scenes_json, "",
          "also write every scene's errors and calibration here (dataset index, vehicle, per horizon): to find "
          "the scenes that rule a mean");
ABSL_FLAG(std::string, name, "", "label for the markdown row");
ABSL_FLAG(int, bootstrap, 2000, "vehicle resamples for the 95 % intervals of the ratio to constant velocity");
ABSL_FLAG(equidiff::Precision, precision, equidiff::Precision::kFp32,
          "fp32, bf16 or int8: the denoiser's products (docs/precision.md; bf16 without AVX512-BF16 runs fp32, "
          "int8 without AVX512-VNNI bf16)");

ABSL_FLAG(std::string, calibration, "weights",
          "the spread calibration applied to the samples before any metric (docs/calibration.md): 'weights' "
          "(the weights' metadata, as the server does), 'none' (the raw samples) or a JSON file of one");
ABSL_FLAG(std::string, fit_dump, "",
          "write, per scene and horizon, the samples' and the truth's deviations from the samples' mean "
          "along and across CalibrationHeading here (the input of scripts/fit_calibration.py)");

using namespace equidiff;

static Point RotateAbout(Point p, Point c, double a) {
  const double dx = p.x - c.x, dy = p.y - c.y;
  return {c.x + dx * std::cos(a) - dy * std::sin(a), c.y + dx * std::sin(a) + dy * std::cos(a)};
}

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("equidiff_eval --weights W --data D [--rotate] [--json out.json]");
  absl::ParseCommandLine(argc, argv);
  auto engine = Engine::Load(absl::GetFlag(FLAGS_weights), {absl::GetFlag(FLAGS_precision)});
  if (!engine.ok()) {
    std::fprintf(stderr, "%s\n", engine.status().ToString().c_str());
    return 1;
  }
  const ModelConfig& cfg = (*engine)->config();
  auto ds = data::ReadDataset(absl::GetFlag(FLAGS_data), cfg);
  if (!ds.ok()) {
    std::fprintf(stderr, "%s\n", ds.status().ToString().c_str());
    return 1;
  }
  std::vector<data::Sample>& all = ds->samples;
  const int max_scenes = absl::GetFlag(FLAGS_max_scenes);
  std::vector<size_t> pick;
  const size_t n = max_scenes > 0 ? std::min<size_t>(max_scenes, all.size()) : all.size();
  for (size_t i = 0; i < n; ++i) pick.push_back(i * all.size() / n);

  const std::string sampler_name = absl::GetFlag(FLAGS_sampler);
  if (sampler_name != "ddim" && sampler_name != "ddpm") {
    std::fprintf(stderr, "--sampler must be ddpm or ddim, got '%s'\n", sampler_name.c_str());
    return 2;
  }
  SamplerSpec sampler{sampler_name == "ddim" ? SamplerKind::kDdim : SamplerKind::kDdpm, absl::GetFlag(FLAGS_ddim_steps)};
  std::mt19937_64 angles(absl::GetFlag(FLAGS_seed) * 7919 + 1);
  std::uniform_real_distribution<double> uni(-M_PI, M_PI);
  std::vector<SampleJob> jobs(n);
  std::vector<std::vector<Point>> truth(n);
  std::vector<double> angle(n, 0.0);
  for (size_t i = 0; i < n; ++i) {
    data::Sample& s = all[pick[i]];
    SampleJob& j = jobs[i];
    j.scene = s.scene;
    truth[i] = s.future;
    j.num_samples = absl::GetFlag(FLAGS_samples);
    j.seed = absl::GetFlag(FLAGS_seed) + i;
    // World-frame noise, the PyTorch twin's convention, so training/evaluate.py --compare can match
    // these numbers draw for draw; --rotate then turns the noise with the scene explicitly. (The
    // server draws in the target's heading frame, which turns with the scene by itself.)
    j.noise_frame = NoiseFrame::kWorld;
    j.sampler = sampler;
    if (absl::GetFlag(FLAGS_rotate)) {
      const double a = angle[i] = uni(angles);
      const Point c = s.scene.target.back();
      for (auto& p : j.scene.target) p = RotateAbout(p, c, a);
      for (auto& nb : j.scene.neighbours)
        for (auto& p : nb) p = RotateAbout(p, c, a);
      for (auto& p : truth[i]) p = RotateAbout(p, c, a);
      j.rotate_noise = true;
      j.noise_rotation << std::cos(a), std::sin(a), -std::sin(a), std::cos(a);  // v -> v R
    }
  }

  // Run in chunks across threads, with progress.
  std::vector<JobResult> results(n);
  const int threads = std::max(1, absl::GetFlag(FLAGS_threads));
  const size_t chunk = 16;
  std::atomic<size_t> next{0}, done{0};
  const auto t0 = std::chrono::steady_clock::now();
  std::atomic<bool> failed{false};
  auto worker = [&] {
    while (true) {
      const size_t a = next.fetch_add(chunk);
      if (a >= n) return;
      const size_t b = std::min(n, a + chunk);
      std::vector<SampleJob> part(jobs.begin() + a, jobs.begin() + b);
      auto r = (*engine)->Run(part, 320);
      if (!r.ok()) {
        std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
        failed = true;
        return;
      }
      for (size_t k = a; k < b; ++k) results[k] = std::move((*r)[k - a]);
      const size_t d = done += b - a;
      const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "\r%zu / %zu scenes, %.1f s, ETA %.0f s   ", d, n, sec, sec / d * (n - d));
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(worker);
  for (auto& t : pool) t.join();
  std::fprintf(stderr, "\n");
  if (failed) return 1;
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  Calibration calibration;
  const std::string cal_flag = absl::GetFlag(FLAGS_calibration);
  if (cal_flag == "weights") {
    calibration = cfg.calibration;
  } else if (cal_flag != "none") {
    std::ifstream f(cal_flag);
    std::stringstream text;
    text << f.rdbuf();
    auto c = ParseCalibration(text.str());
    if (!f || !c.ok()) {
      std::fprintf(stderr, "--calibration %s: %s\n", cal_flag.c_str(), f ? c.status().ToString().c_str() : "cannot read");
      return 2;
    }
    calibration = *c;
  }
  for (size_t i = 0; i < n; ++i) ApplyCalibration(calibration, jobs[i].scene.target, cfg.dt, &results[i].samples);
  if (!absl::GetFlag(FLAGS_fit_dump).empty()) {
    nlohmann::json dump = nlohmann::json::array();
    for (size_t i = 0; i < n; ++i) {
      const Point u = CalibrationHeading(jobs[i].scene.target), v = {-u.y, u.x};
      nlohmann::json scene = {{"vehicle", all[pick[i]].vehicle}, {"along", nlohmann::json::array()},
                              {"across", nlohmann::json::array()}, {"truth", nlohmann::json::array()}};
      for (int t : eval::kHorizonSteps) {
        double mx = 0, my = 0;
        for (const auto& smp : results[i].samples) mx += smp[t].x, my += smp[t].y;
        mx /= results[i].samples.size();
        my /= results[i].samples.size();
        std::vector<double> a, c;
        for (const auto& smp : results[i].samples) {
          a.push_back((smp[t].x - mx) * u.x + (smp[t].y - my) * u.y);
          c.push_back((smp[t].x - mx) * v.x + (smp[t].y - my) * v.y);
        }
        const double tx = truth[i][t].x - mx, ty = truth[i][t].y - my;
        scene["along"].push_back(a);
        scene["across"].push_back(c);
        scene["truth"].push_back({tx * u.x + ty * u.y, tx * v.x + ty * v.y});
      }
      dump.push_back(scene);
    }
    std::ofstream(absl::GetFlag(FLAGS_fit_dump)) << dump.dump() << "\n";
  }

  eval::SampleMetrics model;
  eval::PointMetrics cv_last, cv_1s;
  std::vector<eval::SceneErrors> per_scene;
  for (size_t i = 0; i < n; ++i) {
    model.Add(results[i].samples, truth[i]);
    const std::vector<Point> cv = eval::ConstantVelocity(jobs[i].scene.target, 1, cfg.future_len);
    cv_last.Add(cv, truth[i]);
    cv_1s.Add(eval::ConstantVelocity(jobs[i].scene.target, 5, cfg.future_len), truth[i]);
    per_scene.push_back(eval::MakeSceneErrors(all[pick[i]].vehicle, jobs[i].scene.target, results[i].samples, cv, truth[i]));
  }
  nlohmann::json out = {{"weights", absl::GetFlag(FLAGS_weights)},
                        {"data", absl::GetFlag(FLAGS_data)},
                        {"scenes", n},
                        {"samples_per_scene", absl::GetFlag(FLAGS_samples)},
                        {"sampler", sampler_name == "ddim" ? absl::StrFormat("ddim-%d", sampler.ddim_steps) : "ddpm-200"},
                        {"rotated", absl::GetFlag(FLAGS_rotate)},
                        {"calibration", calibration.horizons_s.empty() ? nlohmann::json("none")
                                                                        : nlohmann::json::parse(CalibrationJson(calibration))},
                        {"variant", VariantName(cfg.variant)},
                        {"precision", PrecisionName((*engine)->precision())},
                        {"equidiff", model.ToJson()},
                        {"cv_last_displacement", cv_last.ToJson()},
                        {"cv_mean_velocity_1s", cv_1s.ToJson()},
                        {"protocol", eval::ProtocolJson(per_scene, absl::GetFlag(FLAGS_samples),
                                                         absl::GetFlag(FLAGS_bootstrap), absl::GetFlag(FLAGS_seed))},
                        {"seconds", seconds},
                        {"ms_per_scene_per_thread", 1e3 * seconds * threads / n},
                        {"threads", threads}};
  if (!absl::GetFlag(FLAGS_json).empty()) std::ofstream(absl::GetFlag(FLAGS_json)) << out.dump(2) << "\n";
  if (!absl::GetFlag(FLAGS_scenes_json).empty()) {
    nlohmann::json scenes = nlohmann::json::array();
    for (size_t i = 0; i < n; ++i) scenes.push_back(eval::SceneErrorsJson(per_scene[i], pick[i]));
    std::ofstream(absl::GetFlag(FLAGS_scenes_json)) << scenes.dump() << "\n";
  }
  auto row = [](const std::string& name, const nlohmann::json& v) {
    std::string s = "| " + name + " |";
    for (double x : v) s += absl::StrFormat(" %.2f |", x);
    return s;
  };
  const std::string label = absl::GetFlag(FLAGS_name).empty() ? VariantName(cfg.variant) : absl::GetFlag(FLAGS_name);
  std::printf("| model | RMSE 1 s | 2 s | 3 s | 4 s | 5 s |\n| --- | --- | --- | --- | --- | --- |\n");
  std::printf("%s\n%s\n", row("CV (last 0.2 s)", out["cv_last_displacement"]["rmse"]).c_str(),
              row("CV (mean velocity, last 1 s)", out["cv_mean_velocity_1s"]["rmse"]).c_str());
  std::printf("%s\n%s\n", row(label + ", 1 sample", out["equidiff"]["one_sample"]["rmse"]).c_str(),
              row(label + ", mean of " + std::to_string(absl::GetFlag(FLAGS_samples)), out["equidiff"]["mean_of_samples"]["rmse"]).c_str());
  std::printf("\nminADE %.2f  minFDE %.2f  miss rate %.3f  NLL@1..5s", out["equidiff"]["min_ade"].get<double>(),
              out["equidiff"]["min_fde"].get<double>(), out["equidiff"]["miss_rate"].get<double>());
  for (double v : out["equidiff"]["nll"]) std::printf(" %.2f", v);
  const nlohmann::json& proto = out["protocol"];
  std::printf("\nmean of %d / CV (last 0.2 s), 95 %% interval over %zu vehicles:", absl::GetFlag(FLAGS_samples),
              proto["vehicles"].get<size_t>());
  for (const auto& r : proto["rmse_ratio_to_cv"])
    std::printf(" %.3f [%.3f, %.3f]", r[0].get<double>(), r[1].get<double>(), r[2].get<double>());
  std::printf("\n%s\n%s\n%s\n%s\n", row("along heading: model", proto["heading_frame"]["model_along"]).c_str(),
              row("along heading: CV", proto["heading_frame"]["cv_along"]).c_str(),
              row("across heading: model", proto["heading_frame"]["model_cross"]).c_str(),
              row("across heading: CV", proto["heading_frame"]["cv_cross"]).c_str());
  std::printf("%s\n", row("model mean (N -> inf, estimated)", proto["averaging"]["rmse_model_mean_estimate"]).c_str());
  const nlohmann::json& cal = proto["calibration"];
  std::printf("%s\n%s\n%s\n%s\n", row("NLL along heading (mean)", cal["nll_along"]["mean"]).c_str(),
              row("NLL across heading (mean)", cal["nll_cross"]["mean"]).c_str(),
              row("truth outside the samples, along", cal["outside_range_along"]).c_str(),
              row("truth outside the samples, across", cal["outside_range_cross"]).c_str());
  std::printf("(calibrated samples leave the truth outside their range in %.3f of the scenes)\n",
              cal["outside_range_if_calibrated"].get<double>());
  // Coverage of the reply's statistics, with 95 % vehicle-bootstrap intervals.
  const nlohmann::json& cov = proto["coverage"];
  std::printf("\ncoverage of the returned statistics (share of truths inside; 95 %% interval over vehicles), calibration: %s\n",
              calibration.horizons_s.empty() ? "none" : "on");
  std::printf("| statistic | 1 s | 2 s | 3 s | 4 s | 5 s |\n| --- | --- | --- | --- | --- | --- |\n");
  for (const char* k : {"ellipse95", "p90", "p50", "nll_along", "nll_cross"}) {
    std::string line = absl::StrFormat("| %s |", k);
    for (const auto& r : cov[k])
      line += absl::StrFormat(" %.3f [%.3f, %.3f] |", r[0].get<double>(), r[1].get<double>(), r[2].get<double>());
    std::printf("%s\n", line.c_str());
  }
  std::printf("\n%zu scenes in %.1f s (%d threads, %s)\n", n, seconds, threads, PrecisionName((*engine)->precision()));
  return 0;
}
