// Weights reload without a restart (docs/serving.md#reloading-weights): the admin RPC switches
// to a second valid file (GetModelInfo, replies and /metrics name it); corrupted files (flipped
// bytes, truncated, a NaN, a wrong checksum) are refused with a message naming the file and the
// fault while the old weights keep serving, bit for bit; a reload under load fails no call, and
// calls running when it started finish on the old weights; SIGHUP reloads a real process.
// Every step waits on observable state (replies, stream snapshots, the log), never on a sleep.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>

#include "support/test_scenes.h"  // Eigen first: httplib.h defines macros that clash with its BLAS path
#include "equidiff/safetensors.h"
#include "equidiff/v1/admin.grpc.pb.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "httplib.h"
#include "ops/inference_server.h"
#include "support/scene_request.h"
#include "support/scheduler_work.h"
#include "support/loopback_server_options.h"

namespace equidiff::server {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

const std::string kShipped = EQUIDIFF_SHIPPED_WEIGHTS;

// One temporary folder for the whole run, removed at exit.
std::string TempDir() {
  static const struct Dir {
    std::string path;
    Dir() {
      std::string t = (fs::temp_directory_path() / "equidiff_reload_XXXXXX").string();
      path = mkdtemp(t.data());
    }
    ~Dir() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  } dir;
  return dir.path;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream b;
  b << in.rdbuf();
  return b.str();
}
void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

// The shipped weights with one more metadata entry: the same tensors, another file (sha, version).
std::string SecondWeights() {
  const std::string path = TempDir() + "/second.safetensors";
  auto f = ReadSafetensors(kShipped);
  EXPECT_TRUE(f.ok()) << f.status();
  f->metadata["reload_test"] = "second copy";
  EXPECT_TRUE(WriteSafetensors(path, f->tensors, f->metadata).ok());
  return path;
}

std::unique_ptr<InferenceServer> StartServer(const std::string& weights) {
  ServerOptions o = equidiff::testing::LoopbackServerOptions();
  o.address = "127.0.0.1:0";
  o.metrics_address = "127.0.0.1:0";
  o.enable_admin_rpc = true;
  o.compute_threads = 1;
  o.step_threads = 1;
  auto s = InferenceServer::Start(weights, o);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(*s) : nullptr;
}

v1::PredictRequest Request(uint64_t seed, int samples = 4, int ddim = 10) {
  std::mt19937 gen(static_cast<unsigned>(seed));
  auto r = testing::RequestFor(testing::RandomScene(gen, 3, {500, 200}), samples, seed, {SamplerKind::kDdim, ddim});
  return r;
}

struct Clients {
  explicit Clients(int port) {
    auto ch = grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials());
    model = v1::EquiDiff::NewStub(ch);
    admin = v1::Admin::NewStub(ch);
  }
  grpc::Status Reload(const std::string& path, v1::ReloadWeightsReply* reply, const std::string& sha = {}) {
    grpc::ClientContext ctx;
    v1::ReloadWeightsRequest req;
    req.set_path(path);
    req.set_expected_sha256(sha);
    return admin->ReloadWeights(&ctx, req, reply);
  }
  v1::ModelInfo Info() {
    grpc::ClientContext ctx;
    v1::ModelInfo info;
    EXPECT_TRUE(model->GetModelInfo(&ctx, v1::GetModelInfoRequest(), &info).ok());
    return info;
  }
  grpc::Status Predict(const v1::PredictRequest& r, v1::PredictResponse* out) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    return model->Predict(&ctx, r, out);
  }
  std::unique_ptr<v1::EquiDiff::Stub> model;
  std::unique_ptr<v1::Admin::Stub> admin;
};

std::string MetricsText(const InferenceServer& s) {
  httplib::Client c("127.0.0.1", s.metrics_port());
  auto res = c.Get("/metrics");
  return res ? res->body : std::string();
}

TEST(ReloadTest, SwitchesToASecondFileAndEverythingNamesIt) {
  auto server = StartServer(kShipped);
  ASSERT_TRUE(server);
  Clients c(server->port());
  const v1::ModelInfo before = c.Info();
  v1::PredictResponse r0;
  ASSERT_TRUE(c.Predict(Request(1), &r0).ok());
  EXPECT_EQ(r0.model_version(), before.model_version());

  const std::string second = SecondWeights();
  v1::ReloadWeightsReply reply;
  auto st = c.Reload(second, &reply);
  ASSERT_TRUE(st.ok()) << st.error_message();
  EXPECT_EQ(reply.previous_model_version(), before.model_version());
  EXPECT_NE(reply.model_version(), before.model_version());
  EXPECT_EQ(reply.path(), second);
  const v1::ModelInfo after = c.Info();
  EXPECT_EQ(after.model_version(), reply.model_version());
  EXPECT_EQ(after.weights_sha256(), reply.weights_sha256());
  EXPECT_NE(after.weights_sha256(), before.weights_sha256());
  v1::PredictResponse r1;
  ASSERT_TRUE(c.Predict(Request(1), &r1).ok());
  EXPECT_EQ(r1.model_version(), reply.model_version());
  // Same tensors, so the same answer bit for bit (and no mixing of engines in a batch).
  ASSERT_EQ(r1.targets_size(), 1);
  EXPECT_EQ(r1.targets(0).SerializeAsString(), r0.targets(0).SerializeAsString());
  const std::string m = MetricsText(*server);
  EXPECT_THAT(m, HasSubstr("equidiff_model_info{model_version=\"" + reply.model_version() +
                           "\",weights_sha256=\"" + reply.weights_sha256() + "\"} 1"));
  EXPECT_THAT(m, HasSubstr("equidiff_model_reloads_total{result=\"ok\"} 1"));
  // Empty path: back to the file the server was started with.
  ASSERT_TRUE(c.Reload("", &reply).ok());
  EXPECT_EQ(reply.model_version(), before.model_version());
  EXPECT_EQ(c.Info().model_version(), before.model_version());
}

TEST(ReloadTest, BadFilesAreRefusedAndTheOldWeightsKeepServing) {
  auto server = StartServer(kShipped);
  ASSERT_TRUE(server);
  Clients c(server->port());
  const v1::ModelInfo before = c.Info();
  v1::PredictResponse want;
  ASSERT_TRUE(c.Predict(Request(7), &want).ok());

  const std::string bytes = ReadBytes(kShipped);
  const std::string dir = TempDir();
  struct Case {
    std::string name, bytes, expect;
  };
  std::vector<Case> cases;
  cases.push_back({"missing.safetensors", "", "cannot open"});
  cases.push_back({"truncated.safetensors", bytes.substr(0, bytes.size() / 2), ""});
  std::string header = bytes;  // a flipped byte in the JSON header
  header[8 + 2] ^= 0x5a;
  cases.push_back({"flipped_header.safetensors", header, ""});
  {  // a NaN in a tensor: the same file, one value changed
    auto f = ReadSafetensors(kShipped);
    ASSERT_TRUE(f.ok());
    auto& t = f->tensors.begin()->second;
    t.values[t.values.size() / 2] = std::nanf("");
    ASSERT_TRUE(WriteSafetensors(dir + "/nan.safetensors", f->tensors, f->metadata).ok());
    cases.push_back({"nan.safetensors", "", "non-finite value"});
  }
  {  // a tensor of the wrong shape
    auto f = ReadSafetensors(kShipped);
    ASSERT_TRUE(f.ok());
    auto& t = f->tensors.rbegin()->second;
    t.values.push_back(0.f);
    t.shape = {static_cast<int64_t>(t.values.size())};
    ASSERT_TRUE(WriteSafetensors(dir + "/shape.safetensors", f->tensors, f->metadata).ok());
    cases.push_back({"shape.safetensors", "", f->tensors.rbegin()->first});
  }
  for (auto& k : cases)
    if (!k.bytes.empty()) WriteBytes(dir + "/" + k.name, k.bytes);

  for (const auto& k : cases) {
    SCOPED_TRACE(k.name);
    v1::ReloadWeightsReply reply;
    auto st = c.Reload(dir + "/" + k.name, &reply);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << st.error_message();
    EXPECT_THAT(st.error_message(), HasSubstr(dir + "/" + k.name));
    EXPECT_THAT(st.error_message(), HasSubstr("still serving " + before.model_version()));
    EXPECT_THAT(st.error_message(), HasSubstr(k.expect));
    std::printf("%s -> %s\n", k.name.c_str(), st.error_message().c_str());
  }
  // A good file with the wrong checksum, and a malformed checksum.
  v1::ReloadWeightsReply reply;
  auto st = c.Reload(SecondWeights(), &reply, std::string(64, '0'));
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(st.error_message(), HasSubstr("SHA-256 is "));
  st = c.Reload(SecondWeights(), &reply, "xyz");
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // A sidecar .json whose sha256 disagrees.
  const std::string with_sidecar = dir + "/sidecar.safetensors";
  WriteBytes(with_sidecar, bytes);
  WriteBytes(dir + "/sidecar.json", "{\"sha256\": \"" + std::string(64, 'a') + "\"}");
  st = c.Reload(with_sidecar, &reply);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_THAT(st.error_message(), HasSubstr("sidecar"));

  const v1::ModelInfo after = c.Info();
  EXPECT_EQ(after.model_version(), before.model_version());
  EXPECT_EQ(after.weights_sha256(), before.weights_sha256());
  v1::PredictResponse got;
  ASSERT_TRUE(c.Predict(Request(7), &got).ok());
  EXPECT_EQ(got.model_version(), before.model_version());
  EXPECT_EQ(got.targets(0).SerializeAsString(), want.targets(0).SerializeAsString());
  EXPECT_THAT(MetricsText(*server), HasSubstr("equidiff_model_reloads_total{result=\"failed\"} " +
                                          std::to_string(cases.size() + 3)));
}

// Below the API: one compute thread given calls pinned to two engines, interleaved (as in the
// moments after a reload), answers each with its own engine's samples bit for bit: its batch
// never mixes weights, and no call waits forever for its engine's batch.
TEST(ReloadTest, OneBatchRunnerServesCallsOfTwoEnginesEachOnItsOwnWeights) {
  auto a = Engine::Load(kShipped);
  ASSERT_TRUE(a.ok()) << a.status();
  auto file = ReadSafetensors(kShipped);
  ASSERT_TRUE(file.ok());
  for (auto& [name, t] : file->tensors)  // other weights, same shapes: another answer
    if (name.find("out") != std::string::npos)
      for (float& v : t.values) v *= 0.5f;
  auto b = Engine::FromFile(std::move(*file));
  ASSERT_TRUE(b.ok()) << b.status();
  const std::shared_ptr<const Engine> engines[2] = {std::move(*a), std::move(*b)};
  Metrics metrics;
  SchedulerOptions o;
  o.compute_threads = 1;
  o.step_threads = 2;
  o.max_batch_rows = 12;  // a few calls fill it, so switches happen with rows waiting
  o.prefetch_contexts = true;
  Scheduler scheduler(o, &metrics);
  std::mt19937 gen(11);
  struct Call {
    Scene scene;
    std::shared_ptr<Work> work;
    std::future<absl::Status> done;
    int engine;
  };
  std::vector<Call> calls;
  for (int i = 0; i < 16; ++i) {
    Call c;
    c.scene = testing::RandomScene(gen, 2);
    c.engine = (i / 3) % 2;  // runs of three calls per engine
    c.work = testing::WorkFor(c.scene, 4, {SamplerKind::kDdim, 10});
    c.work->engine = engines[c.engine];
    c.done = testing::Watch(*c.work);
    ASSERT_TRUE(scheduler.Submit(c.work).ok());
    calls.push_back(std::move(c));
  }
  bool differ = false;
  for (auto& c : calls) {
    ASSERT_TRUE(c.done.get().ok());
    auto want = engines[c.engine]->Run({{c.scene, 4, 7, {SamplerKind::kDdim, 10}}});
    auto other = engines[1 - c.engine]->Run({{c.scene, 4, 7, {SamplerKind::kDdim, 10}}});
    ASSERT_TRUE(want.ok() && other.ok());
    for (int i = 0; i < 4; ++i)
      for (size_t t = 0; t < (*want)[0].samples[i].size(); ++t) {
        ASSERT_EQ(c.work->samples[0][i][t].x, (*want)[0].samples[i][t].x);
        ASSERT_EQ(c.work->samples[0][i][t].y, (*want)[0].samples[i][t].y);
        differ |= (*other)[0].samples[i][t].x != (*want)[0].samples[i][t].x;
      }
  }
  EXPECT_TRUE(differ) << "the two engines should give different answers";
  // A call without an engine is refused by a scheduler that has none of its own.
  auto orphan = testing::WorkFor(calls[0].scene, 1, {});
  EXPECT_EQ(scheduler.Submit(orphan).code(), absl::StatusCode::kFailedPrecondition);
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

// Open-loop unary load at a fixed rate, each call on the callback API.
class Load {
 public:
  struct Call {
    grpc::ClientContext ctx;
    v1::PredictRequest req;
    v1::PredictResponse resp;
    grpc::Status status;
    std::chrono::steady_clock::time_point sent, done;
    bool finished = false;
  };
  Load(v1::EquiDiff::Stub* stub, double rate) : stub_(stub), rate_(rate) {}
  void Start() {
    thread_ = std::thread([this] {
      auto next = std::chrono::steady_clock::now();
      uint64_t i = 0;
      while (!stop_) {
        std::this_thread::sleep_until(next);  // the sender's pace, not an ordering of events
        next += std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(1 / rate_));
        auto call = std::make_unique<Call>();
        call->req = Request(1000 + i++);
        call->ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
        call->sent = std::chrono::steady_clock::now();
        Call* p = call.get();
        {
          std::lock_guard<std::mutex> l(mu_);
          calls_.push_back(std::move(call));
        }
        stub_->async()->Predict(&p->ctx, &p->req, &p->resp, [this, p](grpc::Status s) {
          std::lock_guard<std::mutex> l(mu_);
          p->status = std::move(s);
          p->done = std::chrono::steady_clock::now();
          p->finished = true;
          cv_.notify_all();
        });
      }
    });
  }
  // Stops sending and waits for every call's end.
  void Finish() {
    stop_ = true;
    thread_.join();
    std::unique_lock<std::mutex> l(mu_);
    cv_.wait(l, [this] {
      return std::all_of(calls_.begin(), calls_.end(), [](const auto& c) { return c->finished; });
    });
  }
  // Blocks until `n` calls have finished.
  void WaitFinished(size_t n) {
    std::unique_lock<std::mutex> l(mu_);
    cv_.wait(l, [&] {
      return static_cast<size_t>(std::count_if(calls_.begin(), calls_.end(), [](const auto& c) { return c->finished; })) >= n;
    });
  }
  const std::vector<std::unique_ptr<Call>>& calls() const { return calls_; }

 private:
  v1::EquiDiff::Stub* stub_;
  const double rate_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::unique_ptr<Call>> calls_;
};

TEST(ReloadTest, UnderLoadNoCallFailsAndRunningCallsFinishOnTheOldWeights) {
  auto server = StartServer(kShipped);
  ASSERT_TRUE(server);
  Clients c(server->port());
  const std::string old_version = c.Info().model_version();
  // Saturation, briefly: closed-loop calls one at a time give the service time of one call;
  // batching only adds capacity, so 0.8 / that time is below saturation.
  std::vector<double> one;
  for (int i = 0; i < 6; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    v1::PredictResponse r;
    ASSERT_TRUE(c.Predict(Request(500 + i), &r).ok());
    one.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  const double service_s = Percentile(one, 0.5);
  const double rate = 0.8 / service_s;
  std::printf("one call alone: p50 %.1f ms; load at %.1f calls/s (80%% of one-at-a-time capacity)\n",
              service_s * 1e3, rate);

  Load load(c.model.get(), rate);
  load.Start();
  load.WaitFinished(100);  // warmed up
  // Calls certainly running when the reload starts: streams that have sent a snapshot.
  struct Stream {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientReader<v1::PredictStreamResponse>> reader;
  };
  std::vector<std::unique_ptr<Stream>> streams;
  for (int i = 0; i < 2; ++i) {
    auto s = std::make_unique<Stream>();
    auto req = Request(90 + i, 4, 200);
    req.set_snapshot_every(5);
    s->reader = c.model->PredictStream(&s->ctx, req);
    v1::PredictStreamResponse first;
    ASSERT_TRUE(s->reader->Read(&first));
    ASSERT_TRUE(first.has_snapshot());
    streams.push_back(std::move(s));
  }

  const std::string second = SecondWeights();
  const auto reload_start = std::chrono::steady_clock::now();
  v1::ReloadWeightsReply reply;
  auto st = c.Reload(second, &reply);
  const auto reload_end = std::chrono::steady_clock::now();
  ASSERT_TRUE(st.ok()) << st.error_message();
  size_t sent_at_reload_end;
  {
    sent_at_reload_end = load.calls().size();
  }
  load.WaitFinished(sent_at_reload_end + 100);  // and 100 more after it
  load.Finish();

  for (auto& s : streams) {
    v1::PredictStreamResponse msg;
    std::string version;
    while (s->reader->Read(&msg))
      if (msg.has_result()) version = msg.result().model_version();
    auto fin = s->reader->Finish();
    EXPECT_TRUE(fin.ok()) << fin.error_message();
    EXPECT_EQ(version, old_version) << "a call running at the reload finished on other weights";
  }
  int failed = 0, old_n = 0, new_n = 0;
  std::vector<double> all, during;  // every call's latency; those of calls alive during the reload RPC
  for (size_t i = 0; i < load.calls().size(); ++i) {
    const auto& k = *load.calls()[i];
    if (!k.status.ok()) {
      ++failed;
      ADD_FAILURE() << "call " << i << ": " << k.status.error_message();
      continue;
    }
    if (k.resp.model_version() == old_version) ++old_n;
    else if (k.resp.model_version() == reply.model_version()) ++new_n;
    else ADD_FAILURE() << "unknown version " << k.resp.model_version();
    if (k.sent > reload_end) EXPECT_EQ(k.resp.model_version(), reply.model_version()) << "call " << i;
    const double ms = std::chrono::duration<double, std::milli>(k.done - k.sent).count();
    all.push_back(ms);
    if (k.done >= reload_start && k.sent <= reload_end) during.push_back(ms);
  }
  EXPECT_EQ(failed, 0);
  EXPECT_GT(old_n, 0);
  EXPECT_GT(new_n, 0);
  std::printf("reload under load: %zu calls at %.1f/s, %d failed (%d on the old weights, %d on the new); "
              "all calls p50 %.1f ms, p99 %.1f ms; reload RPC %.1f ms, %zu calls alive during it: p50 %.1f ms, "
              "p99 %.1f ms\n",
              load.calls().size(), rate, failed, old_n, new_n, Percentile(all, 0.5), Percentile(all, 0.99),
              std::chrono::duration<double, std::milli>(reload_end - reload_start).count(), during.size(),
              Percentile(during, 0.5), Percentile(during, 0.99));
}

// SIGHUP on the real binary: reloads --weights (a file replaced in place); a bad replacement is
// logged and the weights already serving stay.
TEST(ReloadTest, SighupReloadsTheWeightsFileOfARealProcess) {
  const std::string dir = TempDir();
  const std::string weights = dir + "/hup.safetensors", out = dir + "/hup.out";
  WriteBytes(weights, ReadBytes(kShipped));
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (!freopen(out.c_str(), "w", stdout) || dup2(fileno(stdout), 2) < 0) _exit(126);  // the log goes to stdout
    execl(EQUIDIFF_SERVER_BIN, EQUIDIFF_SERVER_BIN, ("--weights=" + weights).c_str(), "--address=127.0.0.1:0",
          "--metrics_address=", "--lame_duck_seconds=0", "--compute_threads=1", "--step_threads=1",
          static_cast<char*>(nullptr));
    _exit(127);
  }
  struct Reaper {  // the child never outlives a failed assertion
    pid_t pid;
    ~Reaper() {
      if (pid > 0) {
        kill(pid, SIGKILL);
        waitpid(pid, nullptr, 0);
      }
    }
  } reaper{pid};
  auto wait_for = [](const std::string& file, const std::string& text) {
    const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (std::chrono::steady_clock::now() < until) {
      if (ReadBytes(file).find(text) != std::string::npos) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));  // polling a file's content
    }
    return false;
  };
  ASSERT_TRUE(wait_for(out, "listening on port "));
  const int port = std::stoi(ReadBytes(out).substr(ReadBytes(out).find("listening on port ") + 18));
  Clients c(port);
  const std::string old_version = c.Info().model_version();

  WriteBytes(weights + ".new", ReadBytes(SecondWeights()));
  fs::rename(weights + ".new", weights);
  kill(pid, SIGHUP);
  ASSERT_TRUE(wait_for(out, "weights reloaded"));
  const std::string new_version = c.Info().model_version();
  EXPECT_NE(new_version, old_version);

  const std::string good = ReadBytes(weights);
  WriteBytes(weights + ".new", good.substr(0, good.size() - 1000));
  fs::rename(weights + ".new", weights);
  kill(pid, SIGHUP);
  ASSERT_TRUE(wait_for(out, "reload refused, still serving " + new_version));
  EXPECT_EQ(c.Info().model_version(), new_version);
  v1::PredictResponse r;
  ASSERT_TRUE(c.Predict(Request(3), &r).ok());
  EXPECT_EQ(r.model_version(), new_version);

  kill(pid, SIGTERM);
  int status = 0;
  waitpid(pid, &status, 0);
  reaper.pid = 0;
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
}

}  // namespace
}  // namespace equidiff::server
