#pragma once
// Helpers for the CLI sweep tests: run the real `vitrine` binary of this build on
// (bad) inputs, with a wall-clock and memory limit, and check how it ended.
#include <gtest/gtest.h>

#include <cstddef>
#include <filesystem>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace vitrine::clitest {

namespace fs = std::filesystem;

struct RunResult {
  int exit_code = -1;      // the process's exit status (valid when signal == 0 and !timed_out)
  bool timed_out = false;  // killed after timeout_s
  int signal = 0;          // != 0: ended by this signal (crash, abort, OOM kill)
  std::string out, err;    // standard output and error
  std::string command;     // the command line, for messages
};

// Runs `vitrine args...` (no shell; stdin /dev/null) in the current folder. The child's address
// space is limited to mem_mb (not under AddressSanitizer, which reserves far more), and it is killed
// after timeout_s of wall time.
RunResult RunVitrine(const std::vector<std::string>& args, double timeout_s = 60, std::size_t mem_mb = 4096);

// For a command that runs until stopped (`vitrine serve`): once its standard output contains `ready`,
// calls `while_running(output so far)` (the test talks to it), then sends SIGTERM and returns how it
// ended. A command that never prints `ready` is killed after timeout_s (timed_out).
RunResult RunVitrineService(const std::vector<std::string>& args, const std::string& ready,
                            const std::function<void(const std::string& out)>& while_running, double timeout_s = 60);

// Every regular file under `dir` with its size and content hash.
class DirSnapshot {
 public:
  explicit DirSnapshot(const fs::path& dir);
  // What changed from this snapshot to `later` ("" when nothing did).
  std::string DiffTo(const DirSnapshot& later) const;

 private:
  fs::path dir_;
  std::map<std::string, std::string> files_;  // relative path -> size:hash
};

// Expects a clean refusal: exit `code` (2 bad input, 3 bad options), no signal, no time-out, and an
// error message that mentions every string in `mentions` (file names, flag names, the problem).
void ExpectRefusal(const RunResult& r, int code, const std::vector<std::string>& mentions);

// Expects success (exit 0, no signal, no time-out).
void ExpectSuccess(const RunResult& r);

// Writes `content` to `path` (creating folders) — for making bad inputs.
void WriteBytes(const fs::path& path, const std::string& content);

}  // namespace vitrine::clitest
