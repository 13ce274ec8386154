#include "transport/connection_acceptor.h"

#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>

#include "spdlog/spdlog.h"

namespace equidiff::server {
namespace {

int OpenSpare() { return open("/dev/null", O_RDONLY | O_CLOEXEC); }

void PauseBriefly() { std::this_thread::sleep_for(std::chrono::milliseconds(10)); }

}  // namespace

ConnectionAcceptor::ConnectionAcceptor(int listen_fd,
                                       std::unique_ptr<grpc::experimental::ExternalConnectionAcceptor> grpc_side)
    : listen_fd_(listen_fd), grpc_side_(std::move(grpc_side)) {
  if (pipe2(wake_, O_CLOEXEC | O_NONBLOCK) != 0) wake_[0] = wake_[1] = -1;
  spare_fd_ = OpenSpare();
}

ConnectionAcceptor::~ConnectionAcceptor() {
  Stop();
  for (int fd : {wake_[0], wake_[1], spare_fd_})
    if (fd >= 0) close(fd);
}

void ConnectionAcceptor::Start() { thread_ = std::thread([this] { Loop(); }); }

void ConnectionAcceptor::Stop() {
  if (thread_.joinable()) {
    const char byte = 1;
    while (write(wake_[1], &byte, 1) < 0 && errno == EINTR) {
    }
    thread_.join();
  }
  if (listen_fd_ >= 0) {
    close(listen_fd_);
    listen_fd_ = -1;
  }
}

void ConnectionAcceptor::Loop() {
  pollfd fds[2] = {{listen_fd_, POLLIN, 0}, {wake_[0], POLLIN, 0}};
  for (;;) {
    const int n = poll(fds, 2, -1);
    if (n < 0) {
      if (errno != EINTR) PauseBriefly();
      continue;
    }
    if (fds[1].revents != 0) return;
    if (fds[0].revents != 0) AcceptReady();
  }
}

// Accepts every waiting connection; returns when none is left (EAGAIN).
void ConnectionAcceptor::AcceptReady() {
  for (;;) {
    const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd >= 0) {
      const int yes = 1;
      setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &yes, sizeof(yes));
      grpc::experimental::ExternalConnectionAcceptor::NewConnectionParameters p;
      p.listener_fd = listen_fd_;
      p.fd = fd;  // gRPC owns it from here
      grpc_side_->HandleNewConnection(&p);
      continue;
    }
    switch (errno) {
      case EAGAIN:
        return;
      case EINTR:
      case ECONNABORTED:
        continue;
      case EMFILE:
      case ENFILE:
        DropOneAtDescriptorLimit(errno);
        return;  // back to poll(): the next connection may find a descriptor free
      default:  // ENOBUFS, ENOMEM, ...: transient; never stop accepting
        spdlog::warn("accept4 on the gRPC port failed: {}; retrying", std::strerror(errno));
        PauseBriefly();
        return;
    }
  }
}

void ConnectionAcceptor::DropOneAtDescriptorLimit(int error) {
  const uint64_t n = ++dropped_;
  if ((n & (n - 1)) == 0)  // 1, 2, 4, 8, ...: a flood does not flood the log
    spdlog::error("out of file descriptors (accept4: {}): closed a new connection unserved ({} so far)",
                  std::strerror(error), n);
  if (spare_fd_ < 0) spare_fd_ = OpenSpare();
  if (spare_fd_ >= 0) {
    close(spare_fd_);
    const int fd = accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC);
    if (fd >= 0) close(fd);
    spare_fd_ = OpenSpare();
  }
  // Without a spare (another thread took the freed descriptor) the connection stays in the
  // backlog; a short pause keeps this loop from spinning until descriptors come back.
  if (spare_fd_ < 0) PauseBriefly();
}

}  // namespace equidiff::server
