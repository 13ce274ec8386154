// equidiff_client: call an EquiDiff server, draw its predictions, and load-test it.
//
//   equidiff_client predict --scene scene.json [--svg out.svg] [--json]
//   equidiff_client predict --ngsim FILE --vehicle 1234 --frame 5678 --svg out.svg
//   equidiff_client stream  --scene scene.json --every 20 --svg steps.svg
//   equidiff_client load    --data test.safetensors --concurrency 8 --duration 10 [--sweep 1,2,4,8]
//                           [--json_out report.json] [--html_out report.html]   (or --scene instead of --data)
//   equidiff_client health
// It connects only to the --address it is given (default 127.0.0.1:50051; several
// comma-separated addresses are balanced round robin).
#include <cstdio>
#include <fstream>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "absl/synchronization/mutex.h"
#include "equidiff/data/dataset_io.h"
#include "equidiff/data/sample_builder.h"
#include "google/protobuf/util/json_util.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "channel.h"
#include "tls_credentials.h"
#include "html_report.h"
#include "load_test.h"
#include "request_limits.h"
#include "sampler_flag.h"
#include "scene_json.h"
#include "svg_plot.h"

ABSL_FLAG(std::string, address, "127.0.0.1:50051",
          "server host:port, or several literal IP:port entries, comma-separated, balanced round robin (every subcommand)");
ABSL_FLAG(std::string, scene, "", "scene JSON file (predict, stream; load sends it when there is no --data)");
ABSL_FLAG(std::string, ngsim, "", "NGSIM-layout file to take the scene from (with --vehicle and --frame)");
ABSL_FLAG(int, vehicle, -1, "vehicle id in --ngsim");
ABSL_FLAG(int, frame, -1, "frame (10 Hz, even) in --ngsim");
ABSL_FLAG(std::string, data, "", "dataset file (build_dataset output): scenes for load, or --index for predict");
ABSL_FLAG(int, index, -1, "sample index in --data for predict/stream");
ABSL_FLAG(int, samples, 20, "samples per target");
ABSL_FLAG(uint64_t, seed, 1, "noise seed: sample i of target j uses stream (seed + j, i); load: scene k seed + k");
ABSL_FLAG(std::string, sampler, "ddpm", "ddpm or ddim (any other name is refused)");
ABSL_FLAG(int, ddim_steps, 20, "with --sampler ddim: sampler steps, 2 .. 200");
ABSL_FLAG(std::string, svg, "", "predict/stream: write an SVG figure of the samples, mean and 95 % ellipses here");
ABSL_FLAG(bool, json, false, "print the raw reply as JSON");
ABSL_FLAG(std::string, save_scene, "", "write the scene as JSON here");
ABSL_FLAG(int, every, 20, "stream: snapshot every this many iterations");
ABSL_FLAG(double, deadline, 30, "per-request deadline, seconds");
ABSL_FLAG(bool, check_limits, true,
          "predict/stream: check the request against the server's limits (GetModelInfo) before sending it");
ABSL_FLAG(int, concurrency, 8, "load: requests in flight (closed loop)");
ABSL_FLAG(double, rate, 0, "load: requests per second (open loop; overrides --concurrency)");
ABSL_FLAG(double, duration, 10, "load: measured seconds");
ABSL_FLAG(double, warmup, 2, "load: seconds before measuring");
ABSL_FLAG(std::string, sweep, "", "load: comma-separated concurrency levels, one row each");
ABSL_FLAG(int, max_scenes, 200, "load: scenes taken from --data");
ABSL_FLAG(std::string, json_out, "", "load: write the report(s) as JSON here");
ABSL_FLAG(std::string, html_out, "", "load: write the report(s) as one self-contained HTML page here");
ABSL_FLAG(std::string, ca, "", "TLS: PEM CA that signed the server's certificate (the server runs with --ssl_cert)");
ABSL_FLAG(std::string, cert, "", "mutual TLS: this client's PEM certificate (the server runs with --ssl_client_ca)");
ABSL_FLAG(std::string, key, "", "mutual TLS: the PEM private key of --cert");

using namespace equidiff;
using namespace equidiff::client;

namespace {

// Every subcommand's channel (one construction, so --address means the same everywhere).
absl::StatusOr<std::shared_ptr<grpc::Channel>> Channel() {
  auto credentials =
      MakeChannelCredentials({absl::GetFlag(FLAGS_ca), absl::GetFlag(FLAGS_cert), absl::GetFlag(FLAGS_key)});
  if (!credentials.ok()) return credentials.status();
  return MakeChannel(absl::GetFlag(FLAGS_address), *credentials);
}

absl::Status ApplyOptions(v1::PredictRequest* r) {
  auto sampler = ParseSampler(absl::GetFlag(FLAGS_sampler));
  if (!sampler.ok()) return sampler.status();
  r->set_samples_per_target(absl::GetFlag(FLAGS_samples));
  r->set_seed(absl::GetFlag(FLAGS_seed));
  r->set_sampler(*sampler);
  r->set_ddim_steps(absl::GetFlag(FLAGS_ddim_steps));
  r->set_snapshot_every(absl::GetFlag(FLAGS_every));
  return absl::OkStatus();
}

absl::StatusOr<SceneFile> LoadScene() {
  if (!absl::GetFlag(FLAGS_scene).empty()) return ReadSceneJson(absl::GetFlag(FLAGS_scene));
  ModelConfig cfg;
  if (!absl::GetFlag(FLAGS_data).empty()) {
    auto ds = data::ReadDataset(absl::GetFlag(FLAGS_data), cfg);
    if (!ds.ok()) return ds.status();
    const int i = absl::GetFlag(FLAGS_index);
    if (i < 0 || i >= static_cast<int>(ds->samples.size()))
      return absl::InvalidArgumentError(absl::StrFormat("--index must be in 0 .. %d", ds->samples.size() - 1));
    const auto& s = ds->samples[i];
    return SceneFromSample(s.scene, s.future, std::to_string(s.vehicle));
  }
  if (!absl::GetFlag(FLAGS_ngsim).empty()) {
    auto rows = data::ReadNgsimFile(absl::GetFlag(FLAGS_ngsim));
    if (!rows.ok()) return rows.status();
    data::BuildStats st;
    for (const auto& s : data::BuildSamples(*rows, cfg, {}, &st))
      if (s.vehicle == absl::GetFlag(FLAGS_vehicle) && s.frame == absl::GetFlag(FLAGS_frame))
        return SceneFromSample(s.scene, s.future, std::to_string(s.vehicle));
    return absl::NotFoundError(absl::StrFormat("no sample for vehicle %d at frame %d (it needs 2.8 s before and 5 s after)",
                                               absl::GetFlag(FLAGS_vehicle), absl::GetFlag(FLAGS_frame)));
  }
  return absl::InvalidArgumentError("give --scene, --data with --index, or --ngsim with --vehicle and --frame");
}

void PrintTable(const v1::PredictResponse& r) {
  for (const auto& t : r.targets()) {
    std::printf("target %s (%d neighbours)\n", t.id().c_str(), t.num_neighbours());
    std::printf("   t s    mean x    mean y  ellipse95 a x b m  along sd  cross sd   p50 m   p90 m\n");
    for (int i = 4; i < t.steps_size(); i += 5) {
      const auto& s = t.steps(i);
      std::printf("%5.1f %9.2f %9.2f  %7.2f x %6.2f  %8.2f  %8.2f %7.2f %7.2f\n", s.t(), s.mean().x(), s.mean().y(),
                  s.ellipse95().semi_major(), s.ellipse95().semi_minor(), s.along_track_std(), s.cross_track_std(),
                  s.distance_p50(), s.distance_p90());
    }
  }
  std::printf("ellipse95: where a new draw from the (calibrated) predicted distribution falls with probability 0.95 if "
              "it is Gaussian, allowing for the sample count; p50/p90 likewise; measured coverage: docs/calibration.md\n");
  std::printf("timings ms: queue %.1f, context %.1f, diffusion %.1f, total %.1f; model %s\n", r.timings().queue_ms(),
              r.timings().context_ms(), r.timings().diffusion_ms(), r.timings().total_ms(), r.model_version().c_str());
}

bool WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  return static_cast<bool>(out);
}

int Fail(const std::string& msg) {
  std::fprintf(stderr, "%s\n", msg.c_str());
  return 1;
}

int Predict(bool stream) {
  auto scene = LoadScene();
  if (!scene.ok()) return Fail(scene.status().ToString());
  if (!absl::GetFlag(FLAGS_save_scene).empty()) WriteFile(absl::GetFlag(FLAGS_save_scene), SceneToJson(*scene));
  v1::PredictRequest req = scene->request;
  if (auto s = ApplyOptions(&req); !s.ok()) return Fail(s.ToString());
  req.set_return_samples(true);
  auto channel = Channel();
  if (!channel.ok()) return Fail(channel.status().ToString());
  auto stub = v1::EquiDiff::NewStub(*channel);
  if (absl::GetFlag(FLAGS_check_limits)) {
    // A server that cannot answer this is left to answer the call itself.
    grpc::ClientContext info_ctx;
    info_ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::ModelInfo info;
    if (stub->GetModelInfo(&info_ctx, {}, &info).ok())
      if (auto s = CheckAgainstLimits(req, info, stream); !s.ok()) return Fail(s.ToString());
  }
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(static_cast<int>(absl::GetFlag(FLAGS_deadline) * 1000)));
  v1::PredictResponse resp;
  std::vector<v1::Snapshot> snapshots;
  grpc::Status status;
  if (stream) {
    auto reader = stub->PredictStream(&ctx, req);
    v1::PredictStreamResponse msg;
    while (reader->Read(&msg)) {
      if (msg.has_snapshot()) {
        std::fprintf(stderr, "snapshot after %d iterations (next k = %d)\n", msg.snapshot().iteration(), msg.snapshot().diffusion_step());
        snapshots.push_back(msg.snapshot());
      } else {
        resp = msg.result();
      }
    }
    status = reader->Finish();
  } else {
    status = stub->Predict(&ctx, req, &resp);
  }
  if (!status.ok()) return Fail(absl::StrFormat("%d %s", static_cast<int>(status.error_code()), status.error_message()));
  if (absl::GetFlag(FLAGS_json)) {
    std::string text;
    (void)google::protobuf::util::MessageToJsonString(resp, &text);
    std::printf("%s\n", text.c_str());
  } else {
    PrintTable(resp);
  }
  if (!absl::GetFlag(FLAGS_svg).empty() && resp.targets_size() > 0) {
    const std::string id = resp.targets(0).id();
    std::vector<Panel> panels;
    for (const auto& s : snapshots) {
      Panel p;
      p.title = absl::StrFormat("after %d iterations (k = %d)", s.iteration(), s.diffusion_step());
      for (const auto& t : s.targets())
        if (t.id() == id)
          for (const auto& tr : t.samples()) {
            p.samples.emplace_back();
            for (const auto& q : tr.points()) p.samples.back().push_back({q.x(), q.y()});
          }
      panels.push_back(std::move(p));
    }
    Panel final_panel;
    final_panel.title = absl::StrFormat("target %s: %d samples", id, resp.targets(0).samples_size());
    final_panel.prediction = &resp.targets(0);
    panels.push_back(final_panel);
    if (!WriteFile(absl::GetFlag(FLAGS_svg), RenderSvg(*scene, id, panels))) return Fail("cannot write --svg");
  }
  return 0;
}

// The load run's requests: up to --max_scenes scenes spread over --data (seeds --seed, --seed + 1,
// ...), or the one --scene; the run sends them in turn.
absl::StatusOr<std::vector<v1::PredictRequest>> LoadRequests() {
  std::vector<v1::PredictRequest> out;
  if (absl::GetFlag(FLAGS_data).empty()) {
    if (absl::GetFlag(FLAGS_scene).empty())
      return absl::InvalidArgumentError("load needs --data (a dataset file) or --scene (a scene JSON file)");
    auto scene = ReadSceneJson(absl::GetFlag(FLAGS_scene));
    if (!scene.ok()) return scene.status();
    out.push_back(scene->request);
  } else {
    auto ds = data::ReadDataset(absl::GetFlag(FLAGS_data), ModelConfig{});
    if (!ds.ok()) return ds.status();
    const size_t n = std::min<size_t>(absl::GetFlag(FLAGS_max_scenes), ds->samples.size());
    for (size_t i = 0; i < n; ++i) {
      const auto& s = ds->samples[i * ds->samples.size() / n];
      out.push_back(SceneFromSample(s.scene, s.future, std::to_string(s.vehicle)).request);
    }
  }
  for (size_t i = 0; i < out.size(); ++i) {
    if (auto s = ApplyOptions(&out[i]); !s.ok()) return s;
    out[i].set_seed(absl::GetFlag(FLAGS_seed) + i);
  }
  return out;
}

int Load() {
  LoadOptions o;
  auto channel = Channel();
  if (!channel.ok()) return Fail(channel.status().ToString());
  o.channel = *channel;
  o.address = absl::GetFlag(FLAGS_address);
  auto requests = LoadRequests();
  if (!requests.ok()) return Fail(requests.status().ToString());
  o.requests = std::move(*requests);
  o.rate = absl::GetFlag(FLAGS_rate);
  o.duration_s = absl::GetFlag(FLAGS_duration);
  o.warmup_s = absl::GetFlag(FLAGS_warmup);
  o.deadline_s = absl::GetFlag(FLAGS_deadline);
  nlohmann::json all = nlohmann::json::array();
  std::vector<int> levels;
  if (!absl::GetFlag(FLAGS_sweep).empty()) {
    for (auto part : absl::StrSplit(absl::GetFlag(FLAGS_sweep), ',')) levels.push_back(std::stoi(std::string(part)));
    std::printf("| concurrency | requests/s | samples/s | p50 ms | p90 ms | p99 ms | errors |\n| --- | --- | --- | --- | --- | --- | --- |\n");
  } else {
    levels.push_back(absl::GetFlag(FLAGS_concurrency));
  }
  int errors_total = 0;
  for (int c : levels) {
    o.concurrency = c;
    LoadReport r = RunLoad(o);
    auto j = r.ToJson();
    all.push_back(j);
    errors_total += static_cast<int>(r.completed - r.ok);
    if (levels.size() > 1)
      std::printf("| %d | %.2f | %.1f | %.1f | %.1f | %.1f | %lld |\n", c, j["requests_per_s"].get<double>(),
                  j["samples_per_s"].get<double>(), j["latency_ms"]["p50"].get<double>(), j["latency_ms"]["p90"].get<double>(),
                  j["latency_ms"]["p99"].get<double>(), static_cast<long long>(r.completed - r.ok));
    else
      std::printf("%s", r.ToText().c_str());
    std::fflush(stdout);
  }
  if (!absl::GetFlag(FLAGS_json_out).empty() && !WriteFile(absl::GetFlag(FLAGS_json_out), all.dump(2) + "\n"))
    return Fail("cannot write --json_out");
  if (!absl::GetFlag(FLAGS_html_out).empty() && !WriteFile(absl::GetFlag(FLAGS_html_out), RenderLoadHtml(all)))
    return Fail("cannot write --html_out");
  return errors_total == 0 ? 0 : 3;
}

int Health() {
  auto channel = Channel();
  if (!channel.ok()) return Fail(channel.status().ToString());
  auto stub = grpc::health::v1::Health::NewStub(*channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(3));
  grpc::health::v1::HealthCheckResponse r;
  auto s = stub->Check(&ctx, {}, &r);
  if (!s.ok()) return Fail("health check failed: " + s.error_message());
  std::printf("%s\n", r.status() == grpc::health::v1::HealthCheckResponse::SERVING ? "SERVING" : "NOT_SERVING");
  return r.status() == grpc::health::v1::HealthCheckResponse::SERVING ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("equidiff_client predict|stream|load|health [flags]");
  // absl's --help lists only flags defined in a file named after the binary; ours live in main.cc.
  absl::FlagsUsageConfig usage;
  usage.contains_help_flags = [](absl::string_view file) { return absl::EndsWith(file, "client/src/main.cc"); };
  absl::SetFlagsUsageConfig(usage);
  std::vector<char*> args = absl::ParseCommandLine(argc, argv);
  // Debian builds abseil with its mutex deadlock detector on: a graph update at every lock of
  // gRPC's and our mutexes, measured at 2 % of the load client's time (docs/benchmarks.md).
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  const std::string cmd = args.size() > 1 ? args[1] : "";
  if (cmd == "predict") return Predict(false);
  if (cmd == "stream") return Predict(true);
  if (cmd == "load") return Load();
  if (cmd == "health") return Health();
  std::fprintf(stderr, "usage: equidiff_client predict|stream|load|health [flags]  (--help for flags)\n");
  return 2;
}
