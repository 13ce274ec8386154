// Lame-duck shutdown through real equidiff_server processes on loopback with the shipped
// weights (server/src/ops/lifecycle.h): after SIGTERM health says NOT_SERVING while new calls are
// still served; a call running when the drain starts finishes; the drain deadline cancels what is
// left and the process still exits 0; and a rolling restart of three replicas behind
// round_robin channels under load fails no call (apart from calls refused for their deadline).
// Every step waits for something observable (health status, the server's log line for a state,
// an exit status, per-replica counters), never for a fixed time.
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "load_test.h"
#include "scene_json.h"
#include "support/server_process.h"

namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using grpc::health::v1::HealthCheckResponse;

// One equidiff_server process (tests/support/server_process.h) on loopback `port` (0: the
// kernel picks; a restarted replica takes its predecessor's port back).
class Replica : public equidiff::testing::ServerProcess {
 public:
  Replica(int port, const std::vector<std::string>& flags) : ServerProcess(Args(port, flags)) {}

 private:
  static std::vector<std::string> Args(int port, const std::vector<std::string>& flags) {
    std::vector<std::string> args = {"--weights=" EQUIDIFF_SHIPPED_WEIGHTS,
                                     "--address=127.0.0.1:" + std::to_string(port), "--metrics_address=",
                                     // Three replicas and the load share this machine's cores.
                                     "--compute_threads=1", "--step_threads=1"};
    args.insert(args.end(), flags.begin(), flags.end());
    return args;
  }
};

// The health service's answer for the whole server; UNKNOWN when the call itself fails.
HealthCheckResponse::ServingStatus Health(int port) {
  auto stub = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 1s);
  HealthCheckResponse h;
  return stub->Check(&ctx, {}, &h).ok() ? h.status() : HealthCheckResponse::UNKNOWN;
}

bool WaitFor(const std::function<bool()>& done, std::chrono::milliseconds limit) {
  for (const auto end = Clock::now() + limit; Clock::now() < end; std::this_thread::sleep_for(10ms))
    if (done()) return true;
  return done();
}

equidiff::v1::PredictRequest SceneRequest() {
  auto scene = equidiff::client::ReadSceneJson(EQUIDIFF_SCENE);
  EXPECT_TRUE(scene.ok()) << scene.status();
  equidiff::v1::PredictRequest r = scene.ok() ? scene->request : equidiff::v1::PredictRequest();
  r.set_sampler(equidiff::v1::SAMPLER_DDIM);
  r.set_ddim_steps(10);
  r.set_samples_per_target(20);
  r.set_seed(7);
  return r;
}

std::unique_ptr<equidiff::v1::EquiDiff::Stub> StubFor(const std::string& target,
                                                        const grpc::ChannelArguments& args = {}) {
  return equidiff::v1::EquiDiff::NewStub(grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));
}

// A long call on `port` that is known to be running: DDPM-200 on 300 rows (over a second on one
// compute thread), streamed with a snapshot every `snapshot_every` steps, its first snapshot read.
struct RunningStream {
  RunningStream(int port, int snapshot_every) : stub(StubFor("127.0.0.1:" + std::to_string(port))) {
    auto request = SceneRequest();
    request.set_sampler(equidiff::v1::SAMPLER_DDPM);
    request.set_samples_per_target(300);
    request.set_snapshot_every(snapshot_every);
    ctx.set_deadline(std::chrono::system_clock::now() + 120s);
    reader = stub->PredictStream(&ctx, request);
    running = reader->Read(&msg);
  }
  std::unique_ptr<equidiff::v1::EquiDiff::Stub> stub;
  grpc::ClientContext ctx;
  std::unique_ptr<grpc::ClientReader<equidiff::v1::PredictStreamResponse>> reader;
  equidiff::v1::PredictStreamResponse msg;
  bool running = false;  // its first snapshot came
};

const char kToLameDuck[] = "lifecycle: SERVING -> LAME_DUCK";
const char kToDraining[] = "lifecycle: LAME_DUCK -> DRAINING";
const char kToStopped[] = "lifecycle: DRAINING -> STOPPED";

// (a) SIGTERM: health NOT_SERVING at once, a new call on a new connection still served during
// the lame duck, then the drain and exit 0, each state logged.
TEST(LifecycleProcessTest, LameDuckSaysNotServingButStillServesThenExitsZero) {
  Replica r(0, {"--lame_duck_seconds=4", "--drain_seconds=5"});
  const int port = r.Port();
  ASSERT_GT(port, 0) << r.Output();
  ASSERT_TRUE(WaitFor([&] { return Health(port) == HealthCheckResponse::SERVING; }, 30s)) << r.Output();
  const auto request = SceneRequest();
  r.Signal(SIGTERM);
  ASSERT_TRUE(WaitFor([&] { return Health(port) == HealthCheckResponse::NOT_SERVING; }, 10s)) << r.Output();
  ASSERT_TRUE(r.Logged(kToLameDuck)) << r.Output();
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 10s);
  equidiff::v1::PredictResponse reply;
  const grpc::Status s = StubFor("127.0.0.1:" + std::to_string(port))->Predict(&ctx, request, &reply);
  EXPECT_TRUE(s.ok()) << s.error_code() << ": " << s.error_message();
  EXPECT_EQ(reply.targets_size(), 1);
  // The call was served in the lame duck, not before SIGTERM and not while draining.
  EXPECT_FALSE(r.Logged(kToDraining)) << "the call outlasted the 4 s lame duck: " << r.Output();
  EXPECT_EQ(r.WaitExit(30s), 0) << r.Output();
  const std::string out = r.Output();
  EXPECT_NE(out.find(kToDraining), std::string::npos) << out;
  EXPECT_NE(out.find(kToStopped), std::string::npos) << out;
  EXPECT_LT(out.find(kToLameDuck), out.find(kToDraining));
}

// A long stream running when the lame duck ends is drained: it gets snapshots after DRAINING
// began and finishes OK, then the process exits 0.
TEST(LifecycleProcessTest, CallRunningWhenTheDrainStartsFinishes) {
  Replica r(0, {"--lame_duck_seconds=0.2", "--drain_seconds=60", "--max_samples=300"});
  const int port = r.Port();
  ASSERT_GT(port, 0) << r.Output();
  RunningStream call(port, /*snapshot_every=*/5);
  ASSERT_TRUE(call.running) << call.reader->Finish().error_message();
  r.Signal(SIGTERM);
  bool read_while_draining = false, final_reply = false;
  while (call.reader->Read(&call.msg)) {
    if (r.Logged(kToDraining)) read_while_draining = true;
    if (call.msg.has_result()) final_reply = true;
  }
  const grpc::Status s = call.reader->Finish();
  EXPECT_TRUE(s.ok()) << s.error_code() << ": " << s.error_message();
  EXPECT_TRUE(final_reply);
  EXPECT_TRUE(read_while_draining) << "the stream ended before the drain began; make it longer: " << r.Output();
  EXPECT_EQ(r.WaitExit(30s), 0) << r.Output();
  EXPECT_TRUE(r.Logged(kToStopped)) << r.Output();
}

// Past --drain_seconds what still runs is cancelled, and the process exits 0 all the same.
TEST(LifecycleProcessTest, DrainDeadlineCancelsWhatIsLeftAndStillExitsZero) {
  Replica r(0, {"--lame_duck_seconds=0.1", "--drain_seconds=0.05", "--max_samples=300"});
  const int port = r.Port();
  ASSERT_GT(port, 0) << r.Output();
  RunningStream call(port, /*snapshot_every=*/1);
  ASSERT_TRUE(call.running) << call.reader->Finish().error_message();
  r.Signal(SIGTERM);
  bool final_reply = false;
  while (call.reader->Read(&call.msg)) final_reply = final_reply || call.msg.has_result();
  const grpc::Status s = call.reader->Finish();
  EXPECT_FALSE(s.ok() || final_reply) << "a 300-sample DDPM-200 stream finished within 0.15 s";
  EXPECT_TRUE(s.error_code() == grpc::StatusCode::CANCELLED || s.error_code() == grpc::StatusCode::UNAVAILABLE)
      << s.error_code() << ": " << s.error_message();
  EXPECT_EQ(r.WaitExit(30s), 0) << r.Output();
  EXPECT_TRUE(r.Logged(kToStopped)) << r.Output();
}

// --lame_duck_seconds 0 keeps the old behaviour: straight to DRAINING, exit 0.
TEST(LifecycleProcessTest, NoLameDuckGoesStraightToDraining) {
  Replica r(0, {"--lame_duck_seconds=0"});
  ASSERT_GT(r.Port(), 0) << r.Output();
  r.Signal(SIGTERM);
  EXPECT_EQ(r.WaitExit(30s), 0) << r.Output();
  EXPECT_TRUE(r.Logged("lifecycle: SERVING -> DRAINING")) << r.Output();
  EXPECT_FALSE(r.Logged("LAME_DUCK")) << r.Output();
}

// A second signal cuts the lame duck short (Ctrl-C twice), whenever in the lame duck it comes.
TEST(LifecycleProcessTest, SecondSignalCutsTheLameDuckShort) {
  Replica r(0, {"--lame_duck_seconds=600"});
  ASSERT_GT(r.Port(), 0) << r.Output();
  r.Signal(SIGINT);
  ASSERT_TRUE(WaitFor([&] { return r.Logged(kToLameDuck); }, 10s)) << r.Output();
  r.Signal(SIGINT);
  EXPECT_EQ(r.WaitExit(30s), 0) << r.Output();
  EXPECT_TRUE(r.Logged("cut short by a second signal")) << r.Output();
}

// Times `text` appears in the replica's output so far.
int CountLogged(const Replica& r, const std::string& text) {
  const std::string out = r.Output();
  int n = 0;
  for (size_t at = out.find(text); at != std::string::npos; at = out.find(text, at + 1)) ++n;
  return n;
}

// A signal that arrives while main() is busy (here: each SIGHUP is sent as soon as the log shows
// the reload of the one before under way) is kept for main(), not handed to a thread that takes
// its default action (server/src/ops/signal_inbox.h): that used to end the process with 128 + 1.
TEST(LifecycleProcessTest, SignalsDuringAReloadNeverEndTheProcess) {
  Replica r(0, {"--lame_duck_seconds=0"});
  ASSERT_GT(r.Port(), 0) << r.Output();
  r.Signal(SIGHUP);
  constexpr int kDuringReloads = 3;
  for (int k = 1; k <= kDuringReloads; ++k) {
    const auto until = Clock::now() + 60s;
    while (CountLogged(r, "reloading weights from") < k && r.WaitExit(0ms) == -1 && Clock::now() < until)
      std::this_thread::sleep_for(1ms);  // polling the log: a reload takes tens of ms
    ASSERT_EQ(r.WaitExit(0ms), -1) << "the server ended during reload " << k << ": " << r.Output();
    r.Signal(SIGHUP);
  }
  ASSERT_TRUE(WaitFor([&] { return CountLogged(r, "weights reloaded") > kDuringReloads || r.WaitExit(0ms) != -1; }, 60s))
      << r.Output();
  ASSERT_EQ(r.WaitExit(0ms), -1) << r.Output();
  r.Signal(SIGTERM);
  EXPECT_EQ(r.WaitExit(60s), 0) << r.Output();
  EXPECT_TRUE(r.Logged(kToStopped)) << r.Output();
}

TEST(LifecycleProcessTest, NegativeLameDuckIsRefused) {
  Replica r(0, {"--lame_duck_seconds=-1"});
  EXPECT_EQ(r.WaitExit(30s), 2);
  EXPECT_NE(r.Output().find("--lame_duck_seconds"), std::string::npos) << r.Output();
}

// One finished call of the load.
struct Call {
  int channel = 0;                // index into the load's channels
  double start_s = 0, end_s = 0;  // since the load started
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string message;
  int port = 0;  // the replica that answered (from the call's peer), 0 if unknown
};

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

// (b) Three replicas behind round_robin channels under a steady load, restarted one after
// another (SIGTERM, exit, a new process on the same port, SERVING, taking calls again). Two
// channels over the same three addresses share the load: "health-checked" adds gRPC's
// client-side health checking (service config healthCheckConfig), so it stops picking a replica
// as soon as its health says NOT_SERVING (the lame duck's first moment); "plain" has round_robin
// alone, so it keeps calling a replica through its lame duck (still served) until the GOAWAY.
TEST(LifecycleProcessTest, RollingRestartOfThreeReplicasFailsNoCall) {
  const std::vector<std::string> flags = {"--lame_duck_seconds=2", "--drain_seconds=10", "--log_level=info"};
  std::vector<std::unique_ptr<Replica>> replicas;
  std::vector<int> ports;
  for (int i = 0; i < 3; ++i) {
    replicas.push_back(std::make_unique<Replica>(0, flags));
    ports.push_back(replicas.back()->Port());
    ASSERT_GT(ports.back(), 0) << replicas.back()->Output();
  }
  for (int p : ports) ASSERT_TRUE(WaitFor([&] { return Health(p) == HealthCheckResponse::SERVING; }, 30s));

  const std::string target = absl::StrCat("ipv4:127.0.0.1:", ports[0], ",127.0.0.1:", ports[1], ",127.0.0.1:", ports[2]);
  const char* kChannelNames[] = {"health-checked", "plain"};
  std::vector<std::unique_ptr<equidiff::v1::EquiDiff::Stub>> stubs;
  for (int c = 0; c < 2; ++c) {
    grpc::ChannelArguments args;
    args.SetLoadBalancingPolicyName("round_robin");
    // Reconnect to a restarted replica within a second (gRPC's default backoff starts at 1 s and
    // grows to 120 s).
    args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
    args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
    args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
    if (c == 0) args.SetServiceConfigJSON(R"({"healthCheckConfig": {"serviceName": ""}})");
    stubs.push_back(StubFor(target, args));
  }
  const auto request = SceneRequest();

  // The load: 2 client threads per channel, each at most 4 calls/s (16 calls/s in all), 10 s deadline.
  constexpr int kThreadsPerChannel = 2;
  constexpr auto kPace = 250ms;
  const auto t0 = Clock::now();
  const auto since = [&](Clock::time_point t) { return std::chrono::duration<double>(t - t0).count(); };
  std::mutex mu;
  std::vector<Call> calls;
  std::map<int, int> ok_by_port;
  std::map<std::pair<int, int>, int> ok_by_channel_port;
  std::atomic<bool> stop{false};
  std::vector<std::thread> load;
  for (int c = 0; c < 2; ++c) {
    for (int i = 0; i < kThreadsPerChannel; ++i) {
      load.emplace_back([&, c] {
        for (auto next = Clock::now(); !stop; next += kPace) {
          std::this_thread::sleep_until(next);
          Call call;
          call.channel = c;
          grpc::ClientContext ctx;
          ctx.set_deadline(std::chrono::system_clock::now() + 10s);
          equidiff::v1::PredictResponse reply;
          const auto start = Clock::now();
          const grpc::Status s = stubs[c]->Predict(&ctx, request, &reply);
          call.start_s = since(start);
          call.end_s = since(Clock::now());
          call.code = s.error_code();
          call.message = s.error_message();
          const std::string peer = ctx.peer();  // "ipv4:127.0.0.1:PORT"
          if (const size_t colon = peer.rfind(':'); colon != std::string::npos && colon + 1 < peer.size())
            call.port = std::atoi(peer.c_str() + colon + 1);
          std::lock_guard<std::mutex> l(mu);
          if (s.ok()) {
            ++ok_by_port[call.port];
            ++ok_by_channel_port[{c, call.port}];
          }
          calls.push_back(std::move(call));
          if (Clock::now() > next + kPace) next = Clock::now();  // behind: no burst to catch up
        }
      });
    }
  }
  const auto ok_from = [&](int port) {
    std::lock_guard<std::mutex> l(mu);
    return ok_by_port[port];
  };
  const auto ok_from_channel = [&](int c, int port) {
    std::lock_guard<std::mutex> l(mu);
    return ok_by_channel_port[{c, port}];
  };
  // Every replica takes part, through both channels, before the event starts.
  const bool all_serving = WaitFor([&] {
    for (int c = 0; c < 2; ++c)
      for (int p : ports)
        if (ok_from_channel(c, p) < 2) return false;
    return true;
  }, 60s);
  EXPECT_TRUE(all_serving) << "the load did not reach all three replicas through both channels";

  const double event_start = since(Clock::now());
  std::vector<std::string> steps;
  std::vector<std::array<int, 2>> served_in_lame_duck;  // per replica, per channel
  for (int i = 0; i < 3 && all_serving; ++i) {
    Replica& old = *replicas[i];
    const auto signalled = Clock::now();
    old.Signal(SIGTERM);
    ASSERT_TRUE(WaitFor([&] { return Health(ports[i]) == HealthCheckResponse::NOT_SERVING; }, 10s)) << old.Output();
    const std::array<int, 2> before = {ok_from_channel(0, ports[i]), ok_from_channel(1, ports[i])};
    ASSERT_TRUE(WaitFor([&] { return old.Logged(kToDraining); }, 30s)) << old.Output();
    served_in_lame_duck.push_back({ok_from_channel(0, ports[i]) - before[0], ok_from_channel(1, ports[i]) - before[1]});
    ASSERT_EQ(old.WaitExit(60s), 0) << old.Output();
    const auto exited = Clock::now();
    replicas[i] = std::make_unique<Replica>(ports[i], flags);
    ASSERT_EQ(replicas[i]->Port(), ports[i]) << replicas[i]->Output();
    ASSERT_TRUE(WaitFor([&] { return Health(ports[i]) == HealthCheckResponse::SERVING; }, 30s)) << replicas[i]->Output();
    const auto serving = Clock::now();
    // Both channels have found the new process: it answers load calls from each again.
    const int had0 = ok_from_channel(0, ports[i]), had1 = ok_from_channel(1, ports[i]);
    ASSERT_TRUE(WaitFor([&] { return ok_from_channel(0, ports[i]) >= had0 + 2 && ok_from_channel(1, ports[i]) >= had1 + 2; },
                        60s))
        << "replica " << i << " got no calls";
    steps.push_back(absl::StrFormat("replica %d: exit 0 %.2f s after SIGTERM, SERVING again %.2f s later, "
                                    "calls from both channels %.2f s later",
                                    i, std::chrono::duration<double>(exited - signalled).count(),
                                    std::chrono::duration<double>(serving - exited).count(),
                                    std::chrono::duration<double>(Clock::now() - serving).count()));
  }
  const double event_end = since(Clock::now());
  stop = true;
  for (auto& t : load) t.join();

  // The report per channel: calls, failures by kind, latency of the OK calls during the event.
  std::array<std::vector<std::string>, 2> unexpected;
  for (int c = 0; c < 2; ++c) {
    int64_t all = 0, during = 0, ok_during = 0, deadline_refused = 0;
    std::map<std::string, int64_t> failures;  // "CODE/kind" -> count
    std::vector<double> latency_ms;
    for (const Call& call : calls) {
      if (call.channel != c) continue;
      ++all;
      const bool in_event = call.end_s >= event_start && call.start_s <= event_end;
      if (in_event) ++during;
      if (call.code == grpc::StatusCode::OK) {
        if (in_event) {
          ++ok_during;
          latency_ms.push_back(1000 * (call.end_s - call.start_s));
        }
        continue;
      }
      const auto kind = equidiff::client::ClassifyFailure(grpc::Status(call.code, call.message));
      ++failures[absl::StrCat(call.code, "/", equidiff::client::FailureKindName(kind))];
      if (call.code == grpc::StatusCode::DEADLINE_EXCEEDED) ++deadline_refused;
      else
        unexpected[c].push_back(absl::StrFormat("code %d from port %d, sent %.3f s after the event began: %s", call.code,
                                                call.port, call.start_s - event_start, call.message));
    }
    std::vector<std::string> failure_text;
    for (const auto& [k, n] : failures) failure_text.push_back(absl::StrCat(k, "=", n));
    std::printf("rolling restart, %s channel: %lld calls in all, %lld during the event (%.1f s), %lld of them OK; "
                "failures (code/kind): %s; refused for their deadline: %lld\n",
                kChannelNames[c], static_cast<long long>(all), static_cast<long long>(during), event_end - event_start,
                static_cast<long long>(ok_during), failure_text.empty() ? "none" : absl::StrJoin(failure_text, ", ").c_str(),
                static_cast<long long>(deadline_refused));
    std::printf("rolling restart, %s channel: OK calls during the event: p50 %.1f ms, p99 %.1f ms, max %.1f ms\n",
                kChannelNames[c], Percentile(latency_ms, 0.5), Percentile(latency_ms, 0.99), Percentile(latency_ms, 1.0));
    for (const auto& u : unexpected[c]) std::printf("rolling restart, %s channel: %s\n", kChannelNames[c], u.c_str());
  }
  std::vector<std::string> lame;
  for (const auto& n : served_in_lame_duck) lame.push_back(absl::StrCat(n[0], "/", n[1]));
  std::printf("rolling restart: calls each replica served in its lame duck (health-checked/plain channel): %s\n",
              absl::StrJoin(lame, ", ").c_str());
  for (const auto& s : steps) std::printf("rolling restart: %s\n", s.c_str());
  std::fflush(stdout);
  EXPECT_TRUE(unexpected[0].empty()) << absl::StrJoin(unexpected[0], "\n");
  // Without health checking the client learns of the stop only from the GOAWAY: through the lame
  // duck its calls are served, and a call it sends at the drain's first instant, before the
  // GOAWAY reaches it, can come back CANCELLED (gRPC's Server::Shutdown refuses calls that arrive
  // after it began). Reported above; nothing else may fail.
  for (const Call& call : calls)
    if (call.channel == 1 && call.code != grpc::StatusCode::OK)
      EXPECT_TRUE(call.code == grpc::StatusCode::CANCELLED || call.code == grpc::StatusCode::DEADLINE_EXCEEDED)
          << call.code << ": " << call.message;
  EXPECT_EQ(steps.size(), 3u);
  for (const auto& n : served_in_lame_duck) EXPECT_GT(n[1], 0) << "a replica in its lame duck served no plain call";
}

}  // namespace
