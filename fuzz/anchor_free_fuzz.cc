// PicoDet and YOLOX head decoders (detect/anchor_free_decode) on arbitrary tensor values:
// NaN, infinities and huge logits must give finite boxes inside the input or nothing.
#include <cmath>
#include <cstring>
#include <opencv2/core.hpp>

#include "fuzz_util.h"
#include "vitrine/detect/anchor_free_decode.h"

namespace {

// Fills a [1, n, ch] float tensor from the input bytes, cycling through them.
cv::Mat Tensor(int n, int ch, const std::string& bytes, size_t& pos) {
  int shape[] = {1, n, ch};
  cv::Mat m(3, shape, CV_32F);
  float* p = m.ptr<float>();
  for (size_t i = 0; i < m.total(); ++i) {
    float v = 0;
    if (bytes.size() >= 4) {
      char b[4];
      for (int k = 0; k < 4; ++k) b[k] = bytes[(pos + k) % bytes.size()];
      std::memcpy(&v, b, 4);
      pos += 4;
    }
    p[i] = v;
  }
  return m;
}

void CheckBoxes(const std::vector<vitrine::detect::Candidate>& c, cv::Size in) {
  for (const auto& d : c)
    if (!(std::isfinite(d.box.x) && d.box.x >= 0 && d.box.y >= 0 && d.box.x + d.box.width <= in.width + 1e-3f &&
          d.box.y + d.box.height <= in.height + 1e-3f && d.box.width > 0 && d.box.height > 0 && std::isfinite(d.score)))
      __builtin_trap();
}

}  // namespace

VITRINE_FUZZ_TARGET([](const std::string& text) {
  using namespace vitrine::detect;
  const cv::Size in(64, 64);
  const int nc = 3;
  size_t pos = 0;
  std::vector<cv::Mat> outs;
  const std::vector<int> strides{8, 16, 32, 64};
  for (int s : strides) outs.push_back(Tensor(GridCells(in, s), nc, text, pos));
  for (int s : strides) outs.push_back(Tensor(GridCells(in, s), 32, text, pos));
  CheckBoxes(DecodePicoDet(outs, in, strides, 7, 0.0f, nc, 1, 0), in);
  const std::vector<int> yx{8, 16, 32};
  cv::Mat y = Tensor(GridCells(in, 8) + GridCells(in, 16) + GridCells(in, 32), 5 + nc, text, pos);
  CheckBoxes(DecodeYoloX(y, in, yx, 0.0f, nc, 1, 0), in);
})
