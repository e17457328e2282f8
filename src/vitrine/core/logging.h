#pragma once
// Log set-up for apps: -q (warnings only), default (info), -v (debug), -vv (trace).
namespace vitrine {
void ConfigureLogging(int verbosity);  // <0 quiet, 0 normal, 1 verbose, 2 trace
}
