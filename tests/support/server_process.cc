#include "support/server_process.h"

#include <stdlib.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include "gtest/gtest.h"

namespace equidiff::testing {

ServerProcess::ServerProcess(const std::vector<std::string>& args) {
  std::string name = ::testing::TempDir() + "equidiff-server-XXXXXX";
  out_fd_ = mkstemp(name.data());
  unlink(name.c_str());
  pid_ = fork();
  if (pid_ == 0) {
    dup2(out_fd_, 1);
    dup2(out_fd_, 2);
    std::vector<std::string> copy = args;
    std::vector<char*> argv{const_cast<char*>(EQUIDIFF_SERVER_BIN)};
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0) {
    kill(pid_, SIGCONT);
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  close(out_fd_);
}

std::string ServerProcess::Output() const {
  std::string text;
  char buf[4096];
  for (off_t off = 0;;) {
    const ssize_t n = pread(out_fd_, buf, sizeof(buf), off);
    if (n <= 0) break;
    text.append(buf, n);
    off += n;
  }
  return text;
}

int ServerProcess::Port() const {
  for (int i = 0; i < 3000; ++i) {
    const std::string out = Output();
    const size_t at = out.find("listening on port ");
    if (at != std::string::npos && out.find('\n', at) != std::string::npos) return std::stoi(out.substr(at + 18));
    if (waitpid(pid_, nullptr, WNOHANG) == pid_) return 0;  // it exited
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return 0;
}

}  // namespace equidiff::testing
