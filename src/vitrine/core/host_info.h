#pragma once
// What benchmark tables print about the machine they ran on: CPU model, caches,
// hardware threads and the load average when the bench started (a shared host's
// speed swings with its load, so every table names it).
#include <string>

namespace vitrine {

// "AMD EPYC (L1d 32K, L2 512K, L3 16384K), 2 hardware threads, load average 1.20 at start".
// Caches from /sys/devices/system/cpu/cpu0/cache, else /proc/cpuinfo's "cache size".
std::string DescribeHost();

// CPU time (user + system) of this process in seconds.
double ProcessCpuSeconds();

}  // namespace vitrine
