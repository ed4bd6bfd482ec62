#pragma once
// The CLI as a separate process, for the tests that kill, stop or run several of them at once.
#include <gtest/gtest.h>
#include <fmt/format.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace motionspace::test {

struct Process {
  pid_t pid = -1;
  std::string log;
};

/// Starts `/bin/sh -c COMMAND` with the extra environment `env`, its output to `log`.
inline Process start_shell(const std::string& command_line, const std::vector<std::string>& env, const std::string& log) {
  std::vector<std::string> envs;
  for (char** e = environ; *e; ++e) envs.emplace_back(*e);
  envs.insert(envs.end(), env.begin(), env.end());
  std::vector<char*> envp;
  for (auto& e : envs) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::string command = fmt::format("{{ {}; }} > {} 2>&1", command_line, log);
  std::vector<char*> argv{const_cast<char*>("/bin/sh"), const_cast<char*>("-c"), command.data(), nullptr};
  Process p;
  p.log = log;
  EXPECT_EQ(::posix_spawn(&p.pid, "/bin/sh", nullptr, nullptr, argv.data(), envp.data()), 0);
  return p;
}

/// Starts the CLI (MOTIONSPACE_CLI_PATH) with `args` and the extra environment `env`, its output to `log`.
inline Process start_cli(const std::string& args, const std::vector<std::string>& env, const std::string& log) {
  return start_shell(fmt::format("exec {} {}", MOTIONSPACE_CLI_PATH, args), env, log);
}

/// Exit code of `p` (−signal when killed by one); −1000 when it is still running after `timeout_s`.
inline int wait_exit(const Process& p, double timeout_s) {
  const auto t0 = std::chrono::steady_clock::now();
  int status = 0;
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() < timeout_s) {
    if (::waitpid(p.pid, &status, WNOHANG) == p.pid) return WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(p.pid, SIGKILL);
  ::waitpid(p.pid, &status, 0);
  return -1000;
}

inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace motionspace::test
