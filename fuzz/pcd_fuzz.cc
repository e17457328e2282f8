// PCD (cloud/pcd_io): ascii, binary and binary_compressed (LZF) bodies.
#include "fuzz_util.h"
#include "vitrine/cloud/pcd_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  vitrine::cloud::PcdInfo info;
  vitrine::cloud::ParsePcd(text, "fuzz.pcd", &info);
})
