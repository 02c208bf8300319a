// Child processes of the end-to-end drivers (lps_bench_e2e,
// lps_bench_failover): start one with its output in a log file, stop it
// with SIGINT and, after a grace period, SIGKILL.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <string>
#include <vector>

namespace lps::bench {

// fork + execv of args[0] (an absolute path) with stdout and stderr in log.
inline pid_t Spawn(const std::vector<std::string>& args, const std::string& log) {
  pid_t pid = fork();
  if (pid == 0) {
    int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) dup2(fd, 1), dup2(fd, 2);
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    std::perror("execv");
    _exit(127);
  }
  return pid;
}

// SIGINT, then SIGKILL if it has not exited after grace_s; reaps it.
inline void Stop(pid_t pid, double grace_s) {
  if (pid <= 0) return;
  kill(pid, SIGINT);
  for (int i = 0; i < grace_s * 20; ++i) {
    if (waitpid(pid, nullptr, WNOHANG) == pid) return;
    usleep(50000);
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
}

inline bool Alive(pid_t pid) { return waitpid(pid, nullptr, WNOHANG) == 0; }

}  // namespace lps::bench
