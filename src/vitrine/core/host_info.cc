#include "vitrine/core/host_info.h"

#include <sys/resource.h>

#include <cstdlib>
#include <fmt/format.h>
#include <fstream>
#include <thread>

namespace vitrine {

namespace {

std::string FirstLine(const std::string& path) {
  std::ifstream f(path);
  std::string s;
  std::getline(f, s);
  return s;
}

// Value of the first "key : value" line of /proc/cpuinfo with that key.
std::string CpuInfo(const std::string& key) {
  std::ifstream f("/proc/cpuinfo");
  std::string line;
  while (std::getline(f, line))
    if (line.rfind(key, 0) == 0) {
      const auto colon = line.find(':');
      if (colon != std::string::npos && colon + 2 <= line.size()) return line.substr(colon + 2);
    }
  return "";
}

}  // namespace

std::string DescribeHost() {
  std::string model = CpuInfo("model name");
  if (model.empty()) model = "unknown CPU";
  std::string caches;
  for (int i = 0; i < 8; ++i) {
    const std::string dir = fmt::format("/sys/devices/system/cpu/cpu0/cache/index{}/", i);
    const std::string size = FirstLine(dir + "size");
    if (size.empty()) break;
    const std::string type = FirstLine(dir + "type");
    caches += fmt::format("{}L{}{} {}", caches.empty() ? "" : ", ", FirstLine(dir + "level"),
                          type == "Data" ? "d" : type == "Instruction" ? "i" : "", size);
  }
  if (caches.empty()) {
    const std::string size = CpuInfo("cache size");
    caches = size.empty() ? "caches unknown" : "cache " + size;
  }
  double load[1] = {0};
  if (getloadavg(load, 1) < 1) load[0] = -1;
  return fmt::format("{} ({}), {} hardware threads, load average {:.2f} at start", model, caches,
                     std::thread::hardware_concurrency(), load[0]);
}

double ProcessCpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

}  // namespace vitrine
