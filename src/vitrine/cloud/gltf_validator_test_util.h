#pragma once
// Test helper (cloud tests only): runs the Khronos glTF validator installed in
// tools/gltf-validator by scripts/setup (npm) on a .glb file.
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string>

#include "vitrine/core/file_util.h"

namespace vitrine::cloud::testing_util {

// Returns the number of errors, or -1 when node or the validator is not installed;
// `report` receives the validator's JSON report.
inline int ValidatorErrors(const fs::path& glb, std::string* report) {
  const fs::path tool = fs::path(VITRINE_SOURCE_DIR) / "tools/gltf-validator";
  if (!fs::exists(tool / "node_modules/gltf-validator") || std::system("node --version > /dev/null 2>&1") != 0) {
    return -1;
  }
  const std::string cmd = "node '" + (tool / "validate.js").string() + "' '" + glb.string() + "'";
  FILE* pipe = popen(cmd.c_str(), "r");
  if (!pipe) return -1;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof(buf), pipe)) > 0) report->append(buf, n);
  pclose(pipe);
  const auto j = nlohmann::json::parse(*report);
  return j["issues"]["numErrors"].get<int>();
}

}  // namespace vitrine::cloud::testing_util
