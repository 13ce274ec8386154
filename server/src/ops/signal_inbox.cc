#include "ops/signal_inbox.h"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace equidiff::server {
namespace {

// The handler can reach only globals. -1 when no inbox is installed.
std::atomic<int> g_read_fd{-1};
std::atomic<int> g_write_fd{-1};
sigset_t g_signals;  // what the inbox catches; written before the handler is installed

void CatchSignal(int sig) {
  const int saved_errno = errno;  // the interrupted code may be about to read errno
  const unsigned char byte = static_cast<unsigned char>(sig);
  const int fd = g_write_fd.load(std::memory_order_relaxed);
  // Non-blocking: with the pipe full (64 KiB of unread signals) a signal is dropped, not waited on.
  if (fd >= 0) (void)!write(fd, &byte, 1);
  errno = saved_errno;
}

absl::Status Errno(const char* what) { return absl::InternalError(absl::StrCat(what, ": ", std::strerror(errno))); }

// Reads one caught signal if one is waiting in the pipe.
std::optional<int> TakeCaught() {
  unsigned char byte = 0;
  if (read(g_read_fd.load(), &byte, 1) == 1) return byte;
  return std::nullopt;
}

}  // namespace

absl::StatusOr<std::unique_ptr<SignalInbox>> SignalInbox::Install(std::initializer_list<int> signals) {
  if (g_read_fd.load() >= 0) return absl::FailedPreconditionError("a SignalInbox is already installed");
  int fds[2];
  if (pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) return Errno("pipe2");
  g_read_fd = fds[0];
  g_write_fd = fds[1];
  sigemptyset(&g_signals);
  for (int sig : signals) sigaddset(&g_signals, sig);
  // Blocked first, so that no signal reaches this thread between the handler and the block.
  if (int e = pthread_sigmask(SIG_BLOCK, &g_signals, nullptr); e != 0) {
    errno = e;
    return Errno("pthread_sigmask");
  }
  struct sigaction action {};
  action.sa_handler = CatchSignal;
  action.sa_flags = SA_RESTART;  // a thread the kernel picks resumes its system call
  sigfillset(&action.sa_mask);   // one handler at a time on a thread
  for (int sig : signals)
    if (sigaction(sig, &action, nullptr) != 0) return Errno("sigaction");
  return std::unique_ptr<SignalInbox>(new SignalInbox());
}

SignalInbox::~SignalInbox() {
  struct sigaction action {};
  action.sa_handler = SIG_DFL;
  for (int sig = 1; sig < NSIG; ++sig)
    if (sigismember(&g_signals, sig) == 1) sigaction(sig, &action, nullptr);
  close(g_write_fd.exchange(-1));
  close(g_read_fd.exchange(-1));
}

std::optional<int> SignalInbox::Next(std::optional<std::chrono::milliseconds> timeout) {
  using Clock = std::chrono::steady_clock;
  const auto deadline = timeout ? Clock::now() + *timeout : Clock::time_point::max();
  // Inside ppoll this thread takes the signals too: without another thread open to them (OpenBLAS
  // built single-threaded) they would otherwise stay pending for ever.
  sigset_t open_here;
  pthread_sigmask(SIG_SETMASK, nullptr, &open_here);
  for (int sig = 1; sig < NSIG; ++sig)
    if (sigismember(&g_signals, sig) == 1) sigdelset(&open_here, sig);
  for (;;) {
    if (auto sig = TakeCaught()) return sig;
    timespec wait{};
    timespec* wait_or_forever = nullptr;
    if (timeout) {
      const auto left = std::max(Clock::duration::zero(), deadline - Clock::now());
      const auto ns = std::chrono::duration_cast<std::chrono::nanoseconds>(left).count();
      wait = {static_cast<time_t>(ns / 1'000'000'000), static_cast<long>(ns % 1'000'000'000)};
      wait_or_forever = &wait;
    }
    pollfd fd{g_read_fd.load(), POLLIN, 0};
    const int ready = ppoll(&fd, 1, wait_or_forever, &open_here);
    if (ready == 0) return TakeCaught();  // timed out (a signal may have landed just now)
    if (ready < 0 && errno != EINTR) return std::nullopt;
  }
}

}  // namespace equidiff::server
