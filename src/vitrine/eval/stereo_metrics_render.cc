#include "vitrine/eval/stereo_metrics_render.h"

#include <fmt/format.h>

#include <cmath>
#include <opencv2/imgproc.hpp>

#include "vitrine/core/colormap.h"
#include "vitrine/core/error.h"

namespace vitrine::eval {
namespace {

const cv::Vec3b kBad(0, 0, 255);
const cv::Vec3b kMissing(255, 255, 255);

cv::Mat DimmedGrey(const cv::Mat& left, cv::Size size) {
  cv::Mat grey;
  if (left.empty()) return cv::Mat(size, CV_8UC3, cv::Scalar(40, 40, 40));
  cv::Mat l8 = left;
  if (l8.depth() == CV_16U) l8.convertTo(l8, CV_8U, 1.0 / 257.0);
  if (l8.channels() == 3) {
    cv::cvtColor(l8, grey, cv::COLOR_BGR2GRAY);
  } else if (l8.channels() == 4) {
    cv::cvtColor(l8, grey, cv::COLOR_BGRA2GRAY);
  } else {
    grey = l8;
  }
  if (grey.size() != size || grey.type() != CV_8UC1) return cv::Mat(size, CV_8UC3, cv::Scalar(40, 40, 40));
  grey.convertTo(grey, CV_8U, 0.35);
  cv::Mat out;
  cv::cvtColor(grey, out, cv::COLOR_GRAY2BGR);
  return out;
}

}  // namespace

void ErrorMapOptions::Check() const {
  ProblemList problems("error map options");
  problems.Require(bad_threshold_px > 0, "bad_threshold_px must be > 0");
  problems.ThrowIfAny();
}

cv::Mat RenderErrorMap(const cv::Mat& disparity, const cv::Mat& gt, const cv::Mat& mask, const cv::Mat& left,
                       const ErrorMapOptions& options) {
  options.Check();
  if (disparity.type() != CV_32FC1 || gt.type() != CV_32FC1 || disparity.size() != gt.size() ||
      (!mask.empty() && (mask.type() != CV_8UC1 || mask.size() != gt.size()))) {
    throw Error("RenderErrorMap: needs CV_32FC1 disparity and GT (and CV_8UC1 mask) of one size");
  }
  const double t = options.bad_threshold_px;
  cv::Mat error(gt.size(), CV_32FC1);
  cv::Mat cls(gt.size(), CV_8UC1);  // 0 not evaluated, 1 good, 2 bad, 3 missing
  long long counts[4] = {0, 0, 0, 0};
  for (int r = 0; r < gt.rows; ++r) {
    const float* d = disparity.ptr<float>(r);
    const float* g = gt.ptr<float>(r);
    const uchar* m = mask.empty() ? nullptr : mask.ptr<uchar>(r);
    float* e = error.ptr<float>(r);
    uchar* k = cls.ptr<uchar>(r);
    for (int c = 0; c < gt.cols; ++c) {
      const bool evaluate = (m ? m[c] != 0 : true) && std::isfinite(g[c]);
      e[c] = 0;
      if (!evaluate) {
        k[c] = 0;
      } else if (!std::isfinite(d[c])) {
        k[c] = 3;
      } else {
        const double err = std::abs(static_cast<double>(d[c]) - g[c]);
        e[c] = static_cast<float>(std::min(err, t));
        k[c] = err > t ? 2 : 1;
      }
      ++counts[k[c]];
    }
  }
  ColormapOptions cmap;
  cmap.min_value = 0;
  cmap.max_value = t;
  cmap.colormap = cv::COLORMAP_VIRIDIS;
  cmap.unit = "px |d - gt|";
  cv::Mat out = ColorizeScalarField(error, cmap);  // image on top, colour bar below
  const cv::Mat context = DimmedGrey(left, gt.size());
  for (int r = 0; r < gt.rows; ++r) {
    const uchar* k = cls.ptr<uchar>(r);
    auto* o = out.ptr<cv::Vec3b>(r);
    const auto* ctx = context.ptr<cv::Vec3b>(r);
    for (int c = 0; c < gt.cols; ++c) {
      if (k[c] == 0) o[c] = ctx[c];
      if (k[c] == 2) o[c] = kBad;
      if (k[c] == 3) o[c] = kMissing;
    }
  }

  // Swatch rows: what red / white / dim mean and how much of the mask each is.
  const long long evaluated = counts[1] + counts[2] + counts[3];
  auto pct = [&](long long n) { return evaluated > 0 ? 100.0 * n / evaluated : 0.0; };
  const double font = out.cols < 400 ? 0.35 : 0.45;
  const int line_h = out.cols < 400 ? 16 : 20;
  struct Item {
    cv::Vec3b color;
    std::string text;
  };
  const Item items[] = {{kBad, fmt::format("bad > {:g} px: {:.2f} %", t, pct(counts[2]))},
                        {kMissing, fmt::format("no estimate: {:.2f} %", pct(counts[3]))},
                        {cv::Vec3b(70, 70, 70), "not evaluated"}};
  const int margin = 10, swatch = line_h - 6;
  // The title, wrapped at spaces to the image width.
  std::vector<std::string> lines;
  {
    std::string current;
    std::size_t pos = 0;
    while (pos < options.title.size()) {
      const std::size_t next = std::min(options.title.find(' ', pos), options.title.size());
      const std::string word = options.title.substr(pos, next - pos);
      const std::string candidate = current.empty() ? word : current + " " + word;
      int base = 0;
      if (!current.empty() &&
          cv::getTextSize(candidate, cv::FONT_HERSHEY_SIMPLEX, font, 1, &base).width > out.cols - 2 * margin) {
        lines.push_back(current);
        current = word;
      } else {
        current = candidate;
      }
      pos = next + 1;
    }
    if (!current.empty()) lines.push_back(current);
  }
  // Lay the swatches out left to right, wrapping to a new row when the image is narrow.
  std::vector<std::vector<const Item*>> rows(1);
  int x = margin;
  for (const Item& it : items) {
    int base = 0;
    const int w = swatch + 6 + cv::getTextSize(it.text, cv::FONT_HERSHEY_SIMPLEX, font, 1, &base).width + 16;
    if (x + w > out.cols && !rows.back().empty()) {
      rows.emplace_back();
      x = margin;
    }
    rows.back().push_back(&it);
    x += w;
  }
  const int title_rows = static_cast<int>(lines.size());
  cv::Mat legend(line_h * (title_rows + static_cast<int>(rows.size())) + 6, out.cols, CV_8UC3,
                 cv::Scalar(255, 255, 255));
  int y = 2;
  for (const std::string& line : lines) {
    cv::putText(legend, line, {margin, y + line_h - 5}, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(0, 0, 0), 1,
                cv::LINE_AA);
    y += line_h;
  }
  for (const auto& row : rows) {
    x = margin;
    for (const Item* it : row) {
      const cv::Rect box(x, y + 3, swatch, swatch);
      cv::rectangle(legend, box, cv::Scalar(it->color[0], it->color[1], it->color[2]), cv::FILLED);
      cv::rectangle(legend, box, cv::Scalar(0, 0, 0), 1);
      int base = 0;
      const int tw = cv::getTextSize(it->text, cv::FONT_HERSHEY_SIMPLEX, font, 1, &base).width;
      cv::putText(legend, it->text, {x + swatch + 6, y + line_h - 5}, cv::FONT_HERSHEY_SIMPLEX, font,
                  cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
      x += swatch + 6 + tw + 16;
    }
    y += line_h;
  }
  cv::Mat result;
  cv::vconcat(out, legend, result);
  return result;
}

cv::Mat RenderDisparityPreview(const cv::Mat& disparity, int max_disp) {
  if (disparity.type() != CV_32FC1 || disparity.empty()) throw Error("RenderDisparityPreview: needs CV_32FC1");
  ColormapOptions cmap;
  cmap.min_value = 0;
  cmap.max_value = std::max(1, max_disp);
  cmap.colormap = cv::COLORMAP_JET;
  cmap.unit = "px";
  return ColorizeScalarField(disparity, cmap);
}

}  // namespace vitrine::eval
