// The time slice of every thread of a process, as the kernel reports it in the "se.slice" line
// of /proc/PID/task/*/sched (nanoseconds; Linux 6.12+ EEVDF): how the tests see which threads
// asked for a short slice (server/src/thread_priority.h).
#pragma once

#include <sys/types.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>

namespace equidiff::testing {

// Slice in nanoseconds by thread id; empty where the kernel reports none.
inline std::map<int, long> ThreadSlicesNanos(pid_t pid) {
  std::map<int, long> out;
  for (const auto& task : std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/task")) {
    std::ifstream f(task.path() / "sched");
    for (std::string line; std::getline(f, line);)
      if (line.rfind("se.slice", 0) == 0)
        out[std::stoi(task.path().filename())] = std::stol(line.substr(line.find(':') + 1));
  }
  return out;
}

// How many of those threads run on a slice of `nanos`.
inline long CountThreadsOnSlice(const std::map<int, long>& slices, long nanos) {
  return std::count_if(slices.begin(), slices.end(), [nanos](const auto& s) { return s.second == nanos; });
}

}  // namespace equidiff::testing
