#include "cli_test_util.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <functional>
#include <sstream>

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define VITRINE_CLI_TEST_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define VITRINE_CLI_TEST_SANITIZED 1
#endif
#endif

namespace vitrine::clitest {

namespace {

std::string Quote(const std::string& s) {
  if (s.find_first_of(" '\"\\$*?") == std::string::npos && !s.empty()) return s;
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

// FNV-1a over the bytes: enough to see that a file changed.
std::string HashFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::uint64_t h = 1469598103934665603ull;
  char buf[1 << 15];
  std::size_t size = 0;
  while (in.read(buf, sizeof buf) || in.gcount() > 0) {
    for (std::streamsize i = 0; i < in.gcount(); ++i) h = (h ^ static_cast<unsigned char>(buf[i])) * 1099511628211ull;
    size += static_cast<std::size_t>(in.gcount());
  }
  std::ostringstream s;
  s << size << ":" << std::hex << h;
  return s.str();
}

}  // namespace

namespace {

// RunVitrine's body; `ready` / `while_running` as RunVitrineService (empty: none).
RunResult Run(const std::vector<std::string>& args, double timeout_s, std::size_t mem_mb, const std::string& ready,
              const std::function<void(const std::string&)>& while_running) {
  RunResult r;
  r.command = "vitrine";
  for (const auto& a : args) r.command += " " + Quote(a);
  int out_pipe[2], err_pipe[2];
  if (pipe(out_pipe) != 0 || pipe(err_pipe) != 0) {
    ADD_FAILURE() << "pipe failed";
    return r;
  }
  std::vector<std::string> argv_s = {VITRINE_BINARY};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out_pipe[1], 1);
    dup2(err_pipe[1], 2);
    close(out_pipe[0]);
    close(err_pipe[0]);
    const int devnull = open("/dev/null", O_RDONLY);
    if (devnull >= 0) dup2(devnull, 0);
#ifndef VITRINE_CLI_TEST_SANITIZED
    rlimit lim{};
    lim.rlim_cur = lim.rlim_max = static_cast<rlim_t>(mem_mb) << 20;
    setrlimit(RLIMIT_AS, &lim);
#else
    (void)mem_mb;
    // No leak check for the binary: OpenCV's videoio backends, probed for videos and cameras, leak from
    // libraries they unload again, so LeakSanitizer cannot name them to suppress. ASan/UBSan still stop it.
    setenv("ASAN_OPTIONS", "detect_leaks=0", 1);
#endif
    setpgid(0, 0);
    execv(argv[0], argv.data());
    _exit(127);
  }
  close(out_pipe[1]);
  close(err_pipe[1]);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  bool ready_seen = false;
  int open_fds = 2;
  char buf[8192];
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) {
      r.timed_out = true;
      kill(-pid, SIGKILL);
      kill(pid, SIGKILL);
      break;
    }
    if (poll(fds, 2, static_cast<int>(std::min<long long>(left, 1000))) < 0) continue;
    for (int k = 0; k < 2; ++k) {
      if (fds[k].fd < 0 || !(fds[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      const ssize_t n = read(fds[k].fd, buf, sizeof buf);
      if (n <= 0) {
        close(fds[k].fd);
        fds[k].fd = -1;
        --open_fds;
      } else {
        (k == 0 ? r.out : r.err).append(buf, static_cast<std::size_t>(n));
        if (k == 0 && !ready_seen && !ready.empty() && while_running && r.out.find(ready) != std::string::npos) {
          while_running(r.out);
          kill(pid, SIGTERM);
          ready_seen = true;
        }
      }
    }
  }
  for (auto& f : fds)
    if (f.fd >= 0) close(f.fd);
  int status = 0;
  waitpid(pid, &status, 0);
  if (!r.timed_out) {
    if (WIFSIGNALED(status)) r.signal = WTERMSIG(status);
    if (WIFEXITED(status)) r.exit_code = WEXITSTATUS(status);
  }
  if (!ready.empty() && !ready_seen && !r.timed_out) r.err += "\n[cli test: \"" + ready + "\" never appeared on stdout]";
  return r;
}

}  // namespace

RunResult RunVitrine(const std::vector<std::string>& args, double timeout_s, std::size_t mem_mb) {
  return Run(args, timeout_s, mem_mb, "", {});
}

RunResult RunVitrineService(const std::vector<std::string>& args, const std::string& ready,
                            const std::function<void(const std::string& out)>& while_running, double timeout_s) {
  return Run(args, timeout_s, 4096, ready, while_running);
}

DirSnapshot::DirSnapshot(const fs::path& dir) : dir_(dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  for (auto it = fs::recursive_directory_iterator(dir, ec); it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (ec) break;
    const std::string rel = fs::relative(it->path(), dir, ec).string();
    if (it->is_directory(ec)) {
      files_[rel + "/"] = "dir";
    } else if (it->is_regular_file(ec)) {
      files_[rel] = HashFile(it->path());
    }
  }
}

std::string DirSnapshot::DiffTo(const DirSnapshot& later) const {
  std::string diff;
  for (const auto& [path, h] : files_) {
    auto it = later.files_.find(path);
    if (it == later.files_.end()) diff += "removed " + path + "\n";
    else if (it->second != h) diff += "changed " + path + "\n";
  }
  for (const auto& [path, h] : later.files_) {
    if (!files_.count(path)) diff += "added " + path + "\n";
  }
  return diff;
}

void ExpectRefusal(const RunResult& r, int code, const std::vector<std::string>& mentions) {
  EXPECT_FALSE(r.timed_out) << r.command << ": timed out\n" << r.err;
  EXPECT_EQ(r.signal, 0) << r.command << ": killed by signal " << r.signal << "\n" << r.err;
  EXPECT_EQ(r.exit_code, code) << r.command << "\nstderr: " << r.err;
  for (const auto& m : mentions) {
    EXPECT_NE(r.err.find(m), std::string::npos) << r.command << ": message does not mention '" << m << "'\nstderr: " << r.err;
  }
  EXPECT_EQ(r.err.find("internal error"), std::string::npos) << r.command << "\nstderr: " << r.err;
}

void ExpectSuccess(const RunResult& r) {
  EXPECT_FALSE(r.timed_out) << r.command << ": timed out\n" << r.err;
  EXPECT_EQ(r.signal, 0) << r.command << ": killed by signal " << r.signal << "\n" << r.err;
  EXPECT_EQ(r.exit_code, 0) << r.command << "\nstderr: " << r.err;
}

void WriteBytes(const fs::path& path, const std::string& content) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
}

}  // namespace vitrine::clitest
