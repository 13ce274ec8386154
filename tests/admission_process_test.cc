// Admission through the real server process on the shipped weights: short-deadline calls are
// served after the server has been idle, and after the whole process was stopped
// (kill -STOP, as a stopped container or a VM migration does) for 5 s in the middle of a call.
// Both used to lock such calls out: the idle time and the pause were taken for compute.
#include <signal.h>

#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "gtest/gtest.h"
#include "equidiff/v1/equidiff.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "scene_json.h"
#include "support/server_process.h"

namespace {

using namespace std::chrono_literals;

class AdmissionProcessTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const int port = server_.Port();
    ASSERT_GT(port, 0) << server_.Output();
    stub_ = equidiff::v1::EquiDiff::NewStub(
        grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
    auto scene = equidiff::client::ReadSceneJson(EQUIDIFF_SCENE);
    ASSERT_TRUE(scene.ok()) << scene.status();
    request_ = scene->request;
    request_.set_sampler(equidiff::v1::SAMPLER_DDIM);
    request_.set_ddim_steps(10);
  }
  // The project client's `predict --sampler ddim --ddim_steps 10 --deadline`.
  grpc::Status Call(std::chrono::milliseconds deadline) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + deadline);
    equidiff::v1::PredictResponse reply;
    return stub_->Predict(&ctx, request_, &reply);
  }
  void ExpectServed(int calls, std::chrono::milliseconds deadline, const std::string& after) {
    for (int i = 0; i < calls; ++i) {
      const grpc::Status s = Call(deadline);
      EXPECT_TRUE(s.ok()) << after << ", call " << i << ": " << s.error_message();
    }
  }

  equidiff::testing::ServerProcess server_{{"--weights=" EQUIDIFF_SHIPPED_WEIGHTS, "--address=127.0.0.1:0", "--metrics_address="}};
  std::unique_ptr<equidiff::v1::EquiDiff::Stub> stub_;
  equidiff::v1::PredictRequest request_;
};

// The sequence, its 35 s of quiet shortened to 3 s: with the idle time counted as
// compute, 3 s already refused every 300 ms call after the first.
TEST_F(AdmissionProcessTest, ShortDeadlinesAreServedAfterIdle) {
  ExpectServed(2, 300ms, "at first");
  std::this_thread::sleep_for(3s);  // the scenario: the server idles (nothing is being ordered)
  ExpectServed(5, 300ms, "after 3 s idle");
  ExpectServed(1, 3000ms, "with a long deadline");
  ExpectServed(3, 300ms, "after the long-deadline call");
}

// The process is stopped for 5 s while a DDPM-200 call of 100 samples runs (its first
// snapshot has arrived), then continued: calls with a 1 s deadline are admitted at once.
TEST_F(AdmissionProcessTest, ShortDeadlinesAreServedAfterTheProcessWasStopped) {
  ExpectServed(3, 1000ms, "before the pause");
  equidiff::v1::PredictRequest big = request_;
  big.set_sampler(equidiff::v1::SAMPLER_DDPM);
  big.set_samples_per_target(100);
  big.set_snapshot_every(1);
  big.clear_target_ids();
  big.add_target_ids(request_.target_ids().empty() ? request_.agents(0).id() : request_.target_ids(0));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + 120s);
  auto stream = stub_->PredictStream(&ctx, big);
  equidiff::v1::PredictStreamResponse first;
  ASSERT_TRUE(stream->Read(&first)) << stream->Finish().error_message();  // the call is running
  ASSERT_EQ(kill(server_.pid(), SIGSTOP), 0);
  std::this_thread::sleep_for(5s);  // the scenario: the process is stopped
  ASSERT_EQ(kill(server_.pid(), SIGCONT), 0);
  equidiff::v1::PredictStreamResponse rest;
  while (stream->Read(&rest)) {
  }
  EXPECT_TRUE(stream->Finish().ok());
  const auto t0 = std::chrono::steady_clock::now();
  ExpectServed(5, 1000ms, "after kill -STOP for 5 s and kill -CONT");
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 5s);
}

}  // namespace
