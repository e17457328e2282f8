#pragma once
// Test helpers: where the shared real data lives, and self-cleaning temp folders.
#include <filesystem>
#include <string>

namespace vitrine::testing {

namespace fs = std::filesystem;

// Root of ../shared/data (env VITRINE_SHARED_DATA overrides the build-time default).
fs::path SharedDataDir();
// SharedDataDir()/relative; throws std::runtime_error when it does not exist
// (the shared data is present in CI, so a missing file is a real failure).
fs::path SharedData(const std::string& relative);

// A fresh directory under the system temp dir, removed with its content on destruction
// (kept when env VITRINE_KEEP_TEST_OUTPUT is set, for inspection).
class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "vitrine_test");
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const fs::path& path() const { return path_; }
  fs::path operator/(const std::string& name) const { return path_ / name; }

 private:
  fs::path path_;
};

}  // namespace vitrine::testing
