// Accepts the gRPC port's TCP connections ourselves and hands each to gRPC (its external
// connection acceptor), because gRPC 1.51's own listener stops accepting for good after one
// accept4() failure such as EMFILE ("Too many open files"): the server would then say SERVING
// on its old connections while refusing every new one. Here a failure never ends the loop;
// at the descriptor limit a spare descriptor is given up to accept and close the waiting
// connection (its client sees a prompt close, not a hang), and accepting resumes as soon as
// descriptors are free again.
#pragma once

#include <atomic>
#include <memory>
#include <thread>

#include "grpcpp/server_builder.h"

namespace equidiff::server {

class ConnectionAcceptor {
 public:
  // Takes ownership of `listen_fd` (a bound, listening, non-blocking socket).
  ConnectionAcceptor(int listen_fd, std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> grpc_side);
  ~ConnectionAcceptor();
  ConnectionAcceptor(const ConnectionAcceptor&) = delete;
  ConnectionAcceptor& operator=(const ConnectionAcceptor&) = delete;

  void Start();
  // Stops accepting and closes the listening socket; connections already handed over stay.
  void Stop();
  // Connections closed unserved because the process had no descriptor left for them.
  uint64_t dropped_at_descriptor_limit() const { return dropped_; }

 private:
  void Loop();
  void AcceptReady();
  void DropOneAtDescriptorLimit(int error);

  int listen_fd_;
  int wake_[2] = {-1, -1};  // a pipe: Stop() writes to it to end the poll()
  int spare_fd_ = -1;       // held open so that one accept4() can succeed at the limit
  std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> grpc_side_;
  std::thread thread_;
  std::atomic<uint64_t> dropped_{0};
};

}  // namespace equidiff::server
