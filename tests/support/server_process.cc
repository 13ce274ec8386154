#include "support/server_process.h"

#include <fcntl.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <thread>

#include "gtest/gtest.h"

namespace equidiff::testing {

ServerProcess::ServerProcess(std::vector<std::string> args, ProcessLimits limits) {
  std::string name = ::testing::TempDir() + "equidiff-server-XXXXXX";
  // Close-on-exec so that one server's log file does not leak into the next server started.
  out_fd_ = mkostemp(name.data(), O_CLOEXEC);
  unlink(name.c_str());
  const pid_t parent = getpid();
  pid_ = fork();
  if (pid_ == 0) {
    // Die with the test: no server outlives a test process that crashes or is killed. If the
    // parent died before prctl took effect, nothing would send the signal: check, and leave.
    prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (getppid() != parent) _exit(127);
    if (limits.max_files > 0) {
      rlimit r{static_cast<rlim_t>(limits.max_files), static_cast<rlim_t>(limits.max_files)};
      setrlimit(RLIMIT_NOFILE, &r);
    }
    dup2(out_fd_, 1);  // dup2 clears close-on-exec on 1 and 2
    dup2(out_fd_, 2);
    std::vector<char*> argv{const_cast<char*>(EQUIDIFF_SERVER_BIN)};
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
}

ServerProcess::~ServerProcess() {
  if (pid_ > 0 && !exited_) {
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

int ServerProcess::Port(std::chrono::milliseconds limit) {
  for (const auto end = std::chrono::steady_clock::now() + limit; std::chrono::steady_clock::now() < end;) {
    const std::string out = Output();
    const size_t at = out.find("listening on port ");
    if (at != std::string::npos && out.find('\n', at) != std::string::npos) return std::stoi(out.substr(at + 18));
    if (WaitExit(std::chrono::milliseconds(20)) >= 0) return 0;
  }
  return 0;
}

void ServerProcess::Signal(int sig) const {
  if (pid_ > 0 && !exited_) kill(pid_, sig);
}

int ServerProcess::WaitExit(std::chrono::milliseconds limit) {
  if (exited_) return status_;
  const auto end = std::chrono::steady_clock::now() + limit;
  do {
    int status = 0;
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      status_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      return status_;
    }
    if (limit.count() > 0) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  } while (std::chrono::steady_clock::now() < end);
  return -1;
}

}  // namespace equidiff::testing
