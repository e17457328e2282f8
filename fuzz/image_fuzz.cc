// Disparity and depth PNGs (core/image_io ReadDisparity / ReadDepthPng). These go through
// cv::imread, which takes a path, so the bytes are written to a per-process file in /dev/shm.
#include <unistd.h>

#include <fstream>

#include "fuzz_util.h"
#include "vitrine/core/image_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) {
  static const std::string path = "/dev/shm/vitrine_image_fuzz_" + std::to_string(::getpid()) + ".png";
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
  }
  try {
    vitrine::ReadDisparity(path);
  } catch (const vitrine::InputError&) {
  }
  vitrine::ReadDepthPng(path);
})
