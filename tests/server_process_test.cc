// equidiff_server as a process: start-up errors are a message and an exit code (never an
// abort), a mistyped --log_level is refused, and running out of file descriptors costs some
// connections but never stops the server accepting new ones.
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "support/server_process.h"
#include "support/thread_slices.h"

namespace {

using ::testing::HasSubstr;
using ::testing::Not;

using equidiff::testing::ServerProcess;

const std::string kWeights = "--weights=" EQUIDIFF_FIXTURE_WEIGHTS;

TEST(ServerProcessTest, BadMetricsAddressExitsWithAMessageNotAnAbort) {
  ServerProcess p({kWeights, "--address=127.0.0.1:0", "--metrics_address=127.0.0.1:abc"});
  EXPECT_EQ(p.WaitExit(std::chrono::seconds(30)), 1) << p.Output();
  EXPECT_THAT(p.Output(), HasSubstr("--metrics_address '127.0.0.1:abc': port 'abc' is not a number"));
  EXPECT_THAT(p.Output(), Not(HasSubstr("terminate called")));
  EXPECT_THAT(p.Output(), Not(HasSubstr("listening on port")));
}

TEST(ServerProcessTest, MetricsPortHeldElsewhereExitsWithAMessageNotAnAbort) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
  ASSERT_EQ(listen(fd, 4), 0);
  socklen_t len = sizeof(a);
  getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  const std::string taken = "127.0.0.1:" + std::to_string(ntohs(a.sin_port));
  ServerProcess p({kWeights, "--address=127.0.0.1:0", "--metrics_address=" + taken});
  EXPECT_EQ(p.WaitExit(std::chrono::seconds(30)), 1) << p.Output();
  EXPECT_THAT(p.Output(), HasSubstr("--metrics_address " + taken + ": cannot listen: Address already in use"));
  EXPECT_THAT(p.Output(), Not(HasSubstr("terminate called")));
  close(fd);
}

TEST(ServerProcessTest, MistypedLogLevelIsRefused) {
  ServerProcess p({kWeights, "--address=127.0.0.1:0", "--metrics_address=", "--log_level=verbose"});
  EXPECT_EQ(p.WaitExit(std::chrono::seconds(30)), 2) << p.Output();
  EXPECT_THAT(p.Output(), HasSubstr("--log_level 'verbose': expected trace, debug, info, warn, error"));
}

TEST(ServerProcessTest, MistypedComputePolicyIsRefused) {
  ServerProcess p({kWeights, "--address=127.0.0.1:0", "--metrics_address=", "--compute_policy=lowest"});
  EXPECT_EQ(p.WaitExit(std::chrono::seconds(30)), 2) << p.Output();
  EXPECT_THAT(p.Output(), HasSubstr("--compute_policy lowest: expected normal or idle"));
}

TEST(ServerProcessTest, TimeSliceOutsideTheKernelsRangeIsRefused) {
  ServerProcess p({kWeights, "--address=127.0.0.1:0", "--metrics_address=", "--rpc_slice_us=50"});
  EXPECT_EQ(p.WaitExit(std::chrono::seconds(30)), 2) << p.Output();
  EXPECT_THAT(p.Output(), HasSubstr("--rpc_slice_us 50: time slice 50 us: expected 0 or 100 to 100000"));
}

// main.cc asks for 100 us before gRPC starts its threads; the compute thread, its step helper and
// the encoding thread go back to the kernel's default. --rpc_slice_us=0 leaves every thread there.
TEST(ServerProcessTest, GrpcThreadsGetTheShortSliceAndComputeThreadsTheDefault) {
  const std::vector<std::string> common = {kWeights, "--address=127.0.0.1:0", "--metrics_address=",
                                           "--compute_threads=1", "--step_threads=2"};
  if (equidiff::testing::ThreadSlicesNanos(getpid()).empty())
    GTEST_SKIP() << "this kernel reports no per-thread slices (EEVDF custom slices: Linux 6.12+)";
  ServerProcess p(common);
  ASSERT_GT(p.Port(std::chrono::seconds(30)), 0) << p.Output();
  if (p.Output().find("gRPC threads keep the kernel's time slice") != std::string::npos)
    GTEST_SKIP() << "the kernel or a seccomp profile refuses sched_setattr here: " << p.Output();
  EXPECT_THAT(p.Output(), HasSubstr("gRPC threads' time slice: 100 us (kernel reports 100 us)"));
  const auto slices = equidiff::testing::ThreadSlicesNanos(p.pid());
  EXPECT_EQ(slices.at(p.pid()), 100'000) << "the main thread";
  EXPECT_GE(equidiff::testing::CountThreadsOnSlice(slices, 100'000), 3) << "main and gRPC's threads";
  EXPECT_GE(static_cast<long>(slices.size()) - equidiff::testing::CountThreadsOnSlice(slices, 100'000), 3) << "compute, step helper, encoding";

  auto off = common;
  off.push_back("--rpc_slice_us=0");
  ServerProcess q(off);
  ASSERT_GT(q.Port(std::chrono::seconds(30)), 0) << q.Output();
  EXPECT_EQ(equidiff::testing::CountThreadsOnSlice(equidiff::testing::ThreadSlicesNanos(q.pid()), 100'000), 0);
}

bool HealthServing(int port) {
  auto health = grpc::health::v1::Health::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  grpc::health::v1::HealthCheckResponse h;
  return health->Check(&ctx, {}, &h).ok() && h.status() == grpc::health::v1::HealthCheckResponse::SERVING;
}

// gRPC 1.51's own listener gives up for good after one accept4() EMFILE; the server's
// acceptor must shed the excess connections and go on accepting once they are gone.
TEST(ServerProcessTest, RunningOutOfDescriptorsDoesNotStopAccepting) {
  ServerProcess p({kWeights, "--address=127.0.0.1:0", "--metrics_address="}, {.max_files = 128});
  const int port = p.Port(std::chrono::seconds(30));
  ASSERT_GT(port, 0) << p.Output();
  ASSERT_TRUE(HealthServing(port));
  std::vector<int> flood;
  for (int i = 0; i < 200; ++i) {
    const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
    flood.push_back(fd);
  }
  // The server has hit its limit when it starts closing connections at the door.
  for (int i = 0; i < 250 && p.Output().find("out of file descriptors") == std::string::npos; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_THAT(p.Output(), HasSubstr("out of file descriptors"));
  for (int fd : flood) close(fd);
  // Once the flood is gone, a new connection is accepted and served.
  bool served = false;
  for (int i = 0; i < 20 && !served; ++i) {
    served = HealthServing(port);
    if (!served) std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  EXPECT_TRUE(served) << p.Output();
  EXPECT_EQ(p.WaitExit(std::chrono::milliseconds(0)), -1) << "the server exited: " << p.Output();
}

}  // namespace
