// equidiff_server: serves EquiDiff trajectory predictions over gRPC.
#include <signal.h>
#include <sys/resource.h>

#include <cstdio>
#include <optional>
#include <thread>

#include "absl/flags/flag.h"
#include "absl/flags/parse.h"
#include "absl/flags/usage.h"
#include "absl/flags/usage_config.h"
#include "absl/strings/match.h"
#include "absl/synchronization/mutex.h"
#include "ops/thread_priority.h"
#include "ops/inference_server.h"
#include "ops/signal_inbox.h"
#include "spdlog/spdlog.h"

// Each default is read from a default-constructed ServerOptions (inference_server.h), their one
// source; the flags that only this binary has keep theirs here.
namespace {
const equidiff::server::ServerOptions& Defaults() {
  static const equidiff::server::ServerOptions defaults;
  return defaults;
}
}  // namespace

ABSL_FLAG(std::string, address, Defaults().address, "gRPC listen address");
ABSL_FLAG(std::string, weights, EQUIDIFF_DEFAULT_WEIGHTS, "EquiDiff weights file (safetensors)");
ABSL_FLAG(std::string, metrics_address, Defaults().metrics_address,
          "Prometheus /metrics HTTP address; empty to disable");
ABSL_FLAG(int, max_batch_rows, Defaults().scheduler.max_batch_rows,
          "sample rows per batched diffusion step (per compute thread)");
ABSL_FLAG(double, max_queue_delay_ms, Defaults().scheduler.max_queue_delay_ms,
          "how long an idle compute thread waits to fill its first batch (0: start at once; later requests join the "
          "running batch at its next step)");
ABSL_FLAG(int, max_queue_size, Defaults().scheduler.max_queue_size,
          "requests waiting to start; beyond it calls get RESOURCE_EXHAUSTED");
ABSL_FLAG(int64_t, max_queue_work, Defaults().scheduler.max_queue_work,
          "work waiting to start, in row-steps (sample rows x sampler iterations); beyond it calls get RESOURCE_EXHAUSTED");
ABSL_FLAG(int, max_request_rows, Defaults().scheduler.max_request_rows,
          "most sample rows (targets x samples_per_target) in one request");
ABSL_FLAG(bool, reject_late, Defaults().scheduler.reject_late,
          "refuse (DEADLINE_EXCEEDED) at admission a call whose estimated completion is past its deadline");
ABSL_FLAG(double, admission_margin, Defaults().scheduler.admission_margin,
          "factor admission enlarges its time estimates by; 0: measured from how long admitted calls really took");
ABSL_FLAG(int, compute_threads, Defaults().compute_threads,
          "compute threads, each with its own batch; 0: from the CPUs this process may use (affinity and cgroup quota)");
ABSL_FLAG(int, step_threads, Defaults().step_threads,
          "threads splitting each batch's diffusion steps (lower latency); 0: every usable CPU, up to 8 per batch");
ABSL_FLAG(bool, prefetch_contexts, Defaults().scheduler.prefetch_contexts,
          "encode queued requests on their own thread while the batches step (off: on the compute thread at start)");
ABSL_FLAG(int, compute_nice, Defaults().scheduler.compute_nice,
          "added to the nice value of the compute, step and encoding threads (0-19), so that the gRPC threads "
          "preempt them: refusals and health checks answered at once on a machine busy stepping");
ABSL_FLAG(std::string, compute_policy, Defaults().scheduler.compute_idle_policy ? "idle" : "normal",
          "normal or idle: idle runs the compute, step and encoding threads under SCHED_IDLE, so that a gRPC thread "
          "that wakes takes the core at once (refusals answered without waiting out a compute thread's time slice); "
          "they then also yield to every other normal thread of their cgroup");
ABSL_FLAG(int, rpc_slice_us, 100,
          "time slice (microseconds, 100-100000; 0: the kernel's) the gRPC and metrics threads ask the kernel for; "
          "the compute, step and encoding threads keep the default, so a gRPC thread that wakes preempts them at once "
          "(Linux 6.12+; ignored by older kernels)");
ABSL_FLAG(int, max_samples, Defaults().limits.max_samples, "largest samples_per_target a request may ask for");
ABSL_FLAG(int, max_agents, Defaults().limits.max_agents, "most agents in one request");
ABSL_FLAG(int, max_message_bytes, Defaults().max_message_bytes, "largest request message");
ABSL_FLAG(double, drain_seconds, Defaults().drain_seconds, "on SIGTERM/SIGINT, how long running requests may finish");
ABSL_FLAG(double, lame_duck_seconds, Defaults().lame_duck_seconds,
          "on SIGTERM/SIGINT, how long health says NOT_SERVING while calls are still served (so load balancers move "
          "traffic away) before GOAWAY and the drain; a second signal cuts it short; 0: refuse new calls at once");
ABSL_FLAG(std::string, log_level, "info", "trace, debug, info, warn, error, critical, off");
ABSL_FLAG(std::string, ssl_cert, Defaults().tls.cert_file,
          "PEM server certificate (chain): serve gRPC over TLS (with --ssl_key)");
ABSL_FLAG(std::string, ssl_key, Defaults().tls.key_file, "PEM private key of --ssl_cert");
ABSL_FLAG(std::string, ssl_client_ca, Defaults().tls.client_ca_file,
          "PEM CA bundle: mutual TLS, every client must present a certificate this CA signed");
ABSL_FLAG(equidiff::Precision, precision, Defaults().precision,
          "fp32, bf16 or int8: the denoiser's products (bf16 needs AVX512-BF16, else fp32 with a warning; "
          "int8 also AVX512-VNNI, else bf16)");
// The HTTP/JSON API and request logs (docs/http-api.md).
ABSL_FLAG(std::string, http_address, Defaults().http_address,
          "HTTP/JSON API listen address (POST /v1/predict, /v1/predict:stream, GET /v1/model, /healthz, the web page); "
          "TLS as gRPC with --ssl_cert/--ssl_key/--ssl_client_ca; empty: off");
ABSL_FLAG(int, http_threads, Defaults().http_threads,
          "HTTP/JSON connections served at once (each call holds one for its duration)");
ABSL_FLAG(int, http_timeout_seconds, Defaults().http_timeout_seconds,
          "read and write timeout of each HTTP/JSON connection");
ABSL_FLAG(std::string, web_dir, Defaults().web_dir,
          "folder served at GET / (index.html) and GET /web/... on --http_address; empty: none");
ABSL_FLAG(bool, enable_admin_rpc, Defaults().enable_admin_rpc,
          "serve equidiff.v1.Admin (ReloadWeights: load, validate and switch to a weights file on this machine) on "
          "the gRPC port, with its TLS; for operators only: enable it behind mutual TLS or on a port only they reach. "
          "SIGHUP reloads --weights either way");
ABSL_FLAG(std::string, request_log, Defaults().request_log,
          "one JSON line per call (gRPC and HTTP) to stderr or to this file (appended), written off the serving "
          "threads (dropped and counted in equidiff_request_log_dropped_total when it cannot keep up); empty: off");

namespace {

// Asked for on the main thread before any other starts: gRPC's and the metrics endpoint's
// threads inherit it; the scheduler's threads return to the default (Scheduler::LowerPriority).
bool RequestRpcSlice(int micros) {
  const absl::Status s = equidiff::server::RequestThisThreadSlice(micros);
  if (absl::IsInvalidArgument(s)) {
    std::fprintf(stderr, "--rpc_slice_us %d: %s\n", micros, std::string(s.message()).c_str());
    return false;
  }
  if (!s.ok()) {  // a kernel (or seccomp profile) that refuses: serve, only slower to refuse
    spdlog::warn("gRPC threads keep the kernel's time slice: {}", std::string(s.message()));
    return true;
  }
  spdlog::info("gRPC threads' time slice: {} us (kernel reports {} us)", micros,
               equidiff::server::ThisThreadSliceMicros());
  return true;
}

// spdlog's from_str() turns any unknown name into "off": a typo would silence the server.
bool ParseLogLevel(const std::string& name, spdlog::level::level_enum* level) {
  for (int l = spdlog::level::trace; l <= spdlog::level::off; ++l) {
    const auto e = static_cast<spdlog::level::level_enum>(l);
    const auto view = spdlog::level::to_string_view(e);
    if (name == std::string(view.data(), view.size())) {
      *level = e;
      return true;
    }
  }
  if (name == "warn" || name == "warning") *level = spdlog::level::warn;
  else if (name == "error" || name == "err") *level = spdlog::level::err;
  else return false;
  return true;
}

// Every connection is a descriptor; many distributions start services with a soft limit of
// 1024 and a much higher hard one. Take what we may (connections beyond it are closed at the
// door, not fatal: see connection_acceptor.h).
void RaiseDescriptorLimit() {
  rlimit r{};
  if (getrlimit(RLIMIT_NOFILE, &r) == 0 && r.rlim_cur < r.rlim_max) {
    r.rlim_cur = r.rlim_max;
    setrlimit(RLIMIT_NOFILE, &r);
  }
}

}  // namespace

int main(int argc, char** argv) {
  absl::SetProgramUsageMessage("EquiDiff gRPC inference server. usage: equidiff_server [--weights W] [--address A] [flags]");
  // absl's --help lists only flags defined in a file named after the binary; ours live in main.cc.
  absl::FlagsUsageConfig usage;
  usage.contains_help_flags = [](absl::string_view file) { return absl::EndsWith(file, "server/src/ops/main.cc"); };
  absl::SetFlagsUsageConfig(usage);
  absl::ParseCommandLine(argc, argv);
  // Debian builds abseil with its mutex deadlock detector on: a graph update at every lock of
  // gRPC's and our mutexes, measured at 2 % of the load client's time (docs/benchmarks.md).
  absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
  spdlog::level::level_enum level;
  if (!ParseLogLevel(absl::GetFlag(FLAGS_log_level), &level)) {
    std::fprintf(stderr, "--log_level '%s': expected trace, debug, info, warn, error, critical or off\n",
                 absl::GetFlag(FLAGS_log_level).c_str());
    return 2;
  }
  spdlog::set_level(level);
  RaiseDescriptorLimit();
  // Shutdown (SIGINT, SIGTERM) and reload (SIGHUP) signals come to main through the inbox; threads
  // started from here on block them (server/src/ops/signal_inbox.h says why not sigwait).
  auto signals = equidiff::server::SignalInbox::Install({SIGINT, SIGTERM, SIGHUP});
  if (!signals.ok()) {
    spdlog::critical("cannot install the signal handlers: {}", signals.status().ToString());
    return 1;
  }

  equidiff::server::ServerOptions o;
  o.address = absl::GetFlag(FLAGS_address);
  o.metrics_address = absl::GetFlag(FLAGS_metrics_address);
  o.tls = {absl::GetFlag(FLAGS_ssl_cert), absl::GetFlag(FLAGS_ssl_key), absl::GetFlag(FLAGS_ssl_client_ca)};
  o.scheduler.max_batch_rows = absl::GetFlag(FLAGS_max_batch_rows);
  o.scheduler.max_queue_delay_ms = absl::GetFlag(FLAGS_max_queue_delay_ms);
  o.scheduler.max_queue_size = absl::GetFlag(FLAGS_max_queue_size);
  o.scheduler.max_queue_work = absl::GetFlag(FLAGS_max_queue_work);
  o.scheduler.max_request_rows = absl::GetFlag(FLAGS_max_request_rows);
  o.scheduler.reject_late = absl::GetFlag(FLAGS_reject_late);
  o.scheduler.admission_margin = absl::GetFlag(FLAGS_admission_margin);
  o.scheduler.prefetch_contexts = absl::GetFlag(FLAGS_prefetch_contexts);
  o.scheduler.compute_nice = absl::GetFlag(FLAGS_compute_nice);
  if (o.scheduler.compute_nice < 0 || o.scheduler.compute_nice > 19) {
    std::fprintf(stderr, "--compute_nice %d: expected 0 to 19\n", o.scheduler.compute_nice);
    return 2;
  }
  const std::string policy = absl::GetFlag(FLAGS_compute_policy);
  if (policy != "normal" && policy != "idle") {
    std::fprintf(stderr, "--compute_policy %s: expected normal or idle\n", policy.c_str());
    return 2;
  }
  o.scheduler.compute_idle_policy = policy == "idle";
  o.compute_threads = absl::GetFlag(FLAGS_compute_threads);
  o.step_threads = absl::GetFlag(FLAGS_step_threads);
  o.limits.max_samples = absl::GetFlag(FLAGS_max_samples);
  o.limits.max_agents = absl::GetFlag(FLAGS_max_agents);
  o.max_message_bytes = absl::GetFlag(FLAGS_max_message_bytes);
  o.precision = absl::GetFlag(FLAGS_precision);
  o.http_address = absl::GetFlag(FLAGS_http_address);
  o.http_threads = absl::GetFlag(FLAGS_http_threads);
  o.http_timeout_seconds = absl::GetFlag(FLAGS_http_timeout_seconds);
  o.web_dir = absl::GetFlag(FLAGS_web_dir);
  o.request_log = absl::GetFlag(FLAGS_request_log);
  o.enable_admin_rpc = absl::GetFlag(FLAGS_enable_admin_rpc);
  if (o.http_threads < 1 || o.http_timeout_seconds < 1) {
    std::fprintf(stderr, "--http_threads %d --http_timeout_seconds %d: expected 1 or more\n", o.http_threads,
                 o.http_timeout_seconds);
    return 2;
  }
  if (!RequestRpcSlice(absl::GetFlag(FLAGS_rpc_slice_us))) return 2;
  o.lame_duck_seconds = absl::GetFlag(FLAGS_lame_duck_seconds);
  o.drain_seconds = absl::GetFlag(FLAGS_drain_seconds);
  if (!(o.lame_duck_seconds >= 0) || !(o.drain_seconds >= 0)) {
    std::fprintf(stderr, "--lame_duck_seconds %g --drain_seconds %g: expected 0 or more\n", o.lame_duck_seconds,
                 o.drain_seconds);
    return 2;
  }
  auto server = equidiff::server::InferenceServer::Start(absl::GetFlag(FLAGS_weights), o);
  if (!server.ok()) {
    spdlog::critical("cannot start: {}", server.status().ToString());
    return 1;
  }
  std::printf("listening on port %d\n", (*server)->port());
  std::fflush(stdout);
  // SIGHUP: reload --weights (validated first; a bad file leaves the old weights serving).
  std::optional<int> sig;
  while (!(sig = (*signals)->Next()) || *sig == SIGHUP) {
    if (!sig) continue;
    spdlog::info("received SIGHUP: reloading {}", absl::GetFlag(FLAGS_weights));
    auto r = (*server)->ReloadWeights("");  // logs its outcome, failures included
    (void)r;
  }
  spdlog::info("received signal {}", *sig);
  // Shutdown runs on its own thread (server/src/ops/lifecycle.h); here a second signal cuts the lame duck short.
  std::thread stopping([&] {
    (*server)->Shutdown(std::chrono::milliseconds(static_cast<int64_t>(o.drain_seconds * 1000)),
                        std::chrono::milliseconds(static_cast<int64_t>(o.lame_duck_seconds * 1000)));
  });
  while (!(*server)->lifecycle().WaitUntilAtLeast(equidiff::server::Lifecycle::State::kDraining, std::chrono::milliseconds(0))) {
    const std::optional<int> got = (*signals)->Next(std::chrono::milliseconds(100));
    if (got == SIGHUP) spdlog::warn("SIGHUP while shutting down: weights not reloaded");
    else if (got) (*server)->lifecycle().CutLameDuckShort();
  }
  stopping.join();
  return 0;
}
