#include "vitrine/testing/test_utils.h"

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <stdexcept>

namespace vitrine::testing {

fs::path SharedDataDir() {
  if (const char* env = std::getenv("VITRINE_SHARED_DATA"); env && *env) return fs::path(env);
  return fs::path(VITRINE_SHARED_DATA_DEFAULT);
}

fs::path SharedData(const std::string& relative) {
  fs::path p = SharedDataDir() / relative;
  if (!fs::exists(p)) throw std::runtime_error("shared test data missing: " + p.string());
  return p;
}

TempDir::TempDir(const std::string& prefix) {
  static std::atomic<int> counter{0};
  path_ = fs::temp_directory_path() / (prefix + "_" + std::to_string(getpid()) + "_" + std::to_string(counter++));
  fs::remove_all(path_);
  fs::create_directories(path_);
}

TempDir::~TempDir() {
  if (std::getenv("VITRINE_KEEP_TEST_OUTPUT")) return;
  std::error_code ec;
  fs::remove_all(path_, ec);
}

}  // namespace vitrine::testing
