#include "vitrine/detect/yolo_decode.h"

#include <fmt/format.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "vitrine/core/error.h"

namespace vitrine::detect {

namespace {

// Trims spaces and tabs at both ends.
std::string Trim(const std::string& s) {
  size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

}  // namespace

std::string TensorShape(const cv::Mat& m) {
  std::string s = "[";
  for (int i = 0; i < m.dims; ++i) s += (i ? ", " : "") + std::to_string(m.size[i]);
  return s + "]";
}

const char* LayoutName(OutputLayout layout) {
  switch (layout) {
    case OutputLayout::kAuto: return "auto";
    case OutputLayout::kDarknet: return "darknet";
    case OutputLayout::kYoloV5: return "v5";
    case OutputLayout::kYoloV8: return "v8";
    case OutputLayout::kYoloEndToEnd: return "e2e";
    case OutputLayout::kPicoDet: return "picodet";
    case OutputLayout::kYoloX: return "yolox";
  }
  return "?";
}

OutputLayout ParseLayout(const std::string& name) {
  if (name == "auto") return OutputLayout::kAuto;
  if (name == "darknet") return OutputLayout::kDarknet;
  if (name == "v5" || name == "v7" || name == "yolov5" || name == "yolov7") return OutputLayout::kYoloV5;
  if (name == "v8" || name == "yolov8") return OutputLayout::kYoloV8;
  if (name == "e2e" || name == "end2end") return OutputLayout::kYoloEndToEnd;
  if (name == "picodet") return OutputLayout::kPicoDet;
  if (name == "yolox") return OutputLayout::kYoloX;
  throw OptionsError(fmt::format("unknown output layout \"{}\" (auto, darknet, v5, v7, v8, e2e, picodet, yolox)", name));
}

OutputLayout DetectLayout(const cv::Mat& out, int nc, const std::string& what) {
  if (out.dims == 2) {
    if (out.size[1] == 7 && nc != 2) return OutputLayout::kYoloEndToEnd;
    if (out.size[1] > 5 && (nc <= 0 || out.size[1] == 5 + nc)) return OutputLayout::kDarknet;
  } else if (out.dims == 3) {
    const int a = out.size[1], b = out.size[2];
    if (nc > 0) {
      if (b == 5 + nc) return OutputLayout::kYoloV5;
      if (a == 4 + nc) return OutputLayout::kYoloV8;
    } else {
      if (a > b && b > 5) return OutputLayout::kYoloV5;
      if (b > a && a > 4) return OutputLayout::kYoloV8;
    }
  }
  throw InputError(what, fmt::format("output shape {} fits no known YOLO layout{}", TensorShape(out),
                                     nc > 0 ? fmt::format(" for {} classes ([N, {}] darknet, [B, N, {}] v5/v7, "
                                                          "[B, {}, N] v8, [N, 7] end-to-end)",
                                                          nc, 5 + nc, 5 + nc, 4 + nc)
                                            : std::string()));
}

std::vector<Candidate> DecodeOutput(const cv::Mat& out, OutputLayout layout, cv::Size in, float conf, int nc,
                                    int batch_size, int bi) {
  if (out.type() != CV_32F) throw InputError("model output", "expected float32 output, got type " + std::to_string(out.type()));
  if (layout == OutputLayout::kAuto) layout = DetectLayout(out, nc);
  if (bi < 0 || bi >= batch_size) throw OptionsError("batch index out of range");
  std::vector<Candidate> cands;
  auto bad = [&](const std::string& why) {
    return InputError("model output", fmt::format("shape {} does not fit layout {}: {}", TensorShape(out),
                                                  LayoutName(layout), why));
  };
  const float* data = out.ptr<float>();
  switch (layout) {
    case OutputLayout::kDarknet: {
      // OpenCV gives [rows, 5 + C] for one image and [B, rows, 5 + C] for a batch.
      if (out.dims != 2 && out.dims != 3) throw bad("expected 2 or 3 dimensions");
      const int cols = out.size[out.dims - 1];
      if (cols <= 5 || (nc > 0 && cols != 5 + nc)) throw bad(fmt::format("expected {} columns", 5 + nc));
      if (out.dims == 3 && out.size[0] != batch_size) throw bad(fmt::format("batch {} != {}", out.size[0], batch_size));
      const int all_rows = out.dims == 3 ? out.size[0] * out.size[1] : out.size[0];
      if (all_rows % batch_size != 0) throw bad("rows not divisible by the batch size");
      const int rows = all_rows / batch_size;
      const int C = cols - 5;
      for (int r = bi * rows; r < (bi + 1) * rows; ++r) {
        const float* row = data + static_cast<size_t>(r) * cols;
        const float* cls = row + 5;
        int best = static_cast<int>(std::max_element(cls, cls + C) - cls);
        if (cls[best] < conf || cls[best] <= 0) continue;
        float w = row[2] * in.width, h = row[3] * in.height;
        cands.push_back({cv::Rect2f(row[0] * in.width - w / 2, row[1] * in.height - h / 2, w, h), best, cls[best], bi});
      }
      break;
    }
    case OutputLayout::kYoloV5: {
      if (out.dims != 3) throw bad("expected [B, N, 5 + C]");
      const int B = out.size[0], N = out.size[1], cols = out.size[2];
      if (cols <= 5 || (nc > 0 && cols != 5 + nc)) throw bad(fmt::format("expected {} columns", 5 + nc));
      if (B != batch_size) throw bad(fmt::format("batch {} != {}", B, batch_size));
      const int C = cols - 5;
      const float* base = data + static_cast<size_t>(bi) * N * cols;
      for (int r = 0; r < N; ++r) {
        const float* row = base + static_cast<size_t>(r) * cols;
        const float obj = row[4];
        if (obj < conf) continue;  // score = obj * cls <= obj
        const float* cls = row + 5;
        int best = static_cast<int>(std::max_element(cls, cls + C) - cls);
        float score = obj * cls[best];
        if (score < conf || score <= 0) continue;
        cands.push_back({cv::Rect2f(row[0] - row[2] / 2, row[1] - row[3] / 2, row[2], row[3]), best, score, bi});
      }
      break;
    }
    case OutputLayout::kYoloV8: {
      if (out.dims != 3) throw bad("expected [B, 4 + C, N]");
      const int B = out.size[0], ch = out.size[1], N = out.size[2];
      if (ch <= 4 || (nc > 0 && ch != 4 + nc)) throw bad(fmt::format("expected {} channels", 4 + nc));
      if (B != batch_size) throw bad(fmt::format("batch {} != {}", B, batch_size));
      const int C = ch - 4;
      const float* base = data + static_cast<size_t>(bi) * ch * N;
      for (int i = 0; i < N; ++i) {
        int best = 0;
        float score = base[static_cast<size_t>(4) * N + i];
        for (int c = 1; c < C; ++c) {
          float s = base[static_cast<size_t>(4 + c) * N + i];
          if (s > score) score = s, best = c;
        }
        if (score < conf || score <= 0) continue;
        float cx = base[i], cy = base[N + i], w = base[2 * N + i], h = base[3 * N + i];
        cands.push_back({cv::Rect2f(cx - w / 2, cy - h / 2, w, h), best, score, bi});
      }
      break;
    }
    case OutputLayout::kYoloEndToEnd: {
      if (out.dims != 2 || out.size[1] != 7) throw bad("expected [N, 7]");
      for (int r = 0; r < out.size[0]; ++r) {
        const float* row = data + static_cast<size_t>(r) * 7;
        if (static_cast<int>(row[0]) != bi || row[6] < conf) continue;
        int cls = static_cast<int>(row[5]);
        if (cls < 0 || (nc > 0 && cls >= nc)) throw bad(fmt::format("class {} out of range", cls));
        cands.push_back({cv::Rect2f(row[1], row[2], row[3] - row[1], row[4] - row[2]), cls, row[6], bi});
      }
      break;
    }
    case OutputLayout::kPicoDet:
    case OutputLayout::kYoloX:
      throw OptionsError(fmt::format("layout {} is decoded by anchor_free_decode.h, not DecodeOutput", LayoutName(layout)));
    case OutputLayout::kAuto: break;
  }
  return cands;
}

InputTransform InputTransform::Stretch(cv::Size image, cv::Size input) {
  InputTransform t;
  t.image_size = image;
  t.input_size = input;
  t.scale_x = static_cast<double>(input.width) / image.width;
  t.scale_y = static_cast<double>(input.height) / image.height;
  return t;
}

InputTransform InputTransform::Letterbox(cv::Size image, cv::Size input) {
  InputTransform t;
  t.image_size = image;
  t.input_size = input;
  double s = std::min(static_cast<double>(input.width) / image.width, static_cast<double>(input.height) / image.height);
  t.scale_x = t.scale_y = s;
  int w = static_cast<int>(std::round(image.width * s)), h = static_cast<int>(std::round(image.height * s));
  t.pad_x = (input.width - w) / 2;
  t.pad_y = (input.height - h) / 2;
  return t;
}

InputTransform InputTransform::LetterboxTopLeft(cv::Size image, cv::Size input) {
  InputTransform t = Letterbox(image, input);
  t.pad_x = t.pad_y = 0;
  return t;
}

cv::Rect2f InputTransform::ToImage(const cv::Rect2f& b, bool clip) const {
  double x0 = (b.x - pad_x) / scale_x, y0 = (b.y - pad_y) / scale_y;
  double x1 = (b.x + b.width - pad_x) / scale_x, y1 = (b.y + b.height - pad_y) / scale_y;
  if (clip) {
    x0 = std::clamp(x0, 0.0, static_cast<double>(image_size.width));
    x1 = std::clamp(x1, 0.0, static_cast<double>(image_size.width));
    y0 = std::clamp(y0, 0.0, static_cast<double>(image_size.height));
    y1 = std::clamp(y1, 0.0, static_cast<double>(image_size.height));
  }
  return cv::Rect2f(static_cast<float>(x0), static_cast<float>(y0), static_cast<float>(x1 - x0),
                    static_cast<float>(y1 - y0));
}

cv::Mat ApplyInputTransform(const cv::Mat& bgr, const InputTransform& t, int interpolation, double pad) {
  const int w = std::min(t.input_size.width, static_cast<int>(std::round(t.image_size.width * t.scale_x)));
  const int h = std::min(t.input_size.height, static_cast<int>(std::round(t.image_size.height * t.scale_y)));
  if (w == t.input_size.width && h == t.input_size.height) {
    cv::Mat out;
    cv::resize(bgr, out, t.input_size, 0, 0, interpolation);
    return out;
  }
  cv::Mat canvas(t.input_size, bgr.type(), cv::Scalar::all(pad));
  cv::Mat roi = canvas(cv::Rect(static_cast<int>(t.pad_x), static_cast<int>(t.pad_y), w, h));
  cv::resize(bgr, roi, roi.size(), 0, 0, interpolation);
  return canvas;
}

std::vector<int> ClassWiseNms(const std::vector<Candidate>& cands, float iou, int max_dets) {
  std::map<int, std::vector<int>> by_class;
  for (int i = 0; i < static_cast<int>(cands.size()); ++i) by_class[cands[i].class_index].push_back(i);
  std::vector<int> keep;
  for (const auto& [cls, idx] : by_class) {
    std::vector<cv::Rect2d> boxes;
    std::vector<float> scores;
    for (int i : idx) {
      boxes.emplace_back(cands[i].box);
      scores.push_back(cands[i].score);
    }
    std::vector<int> kept;
    cv::dnn::NMSBoxes(boxes, scores, 0.0f, iou, kept);
    for (int k : kept) keep.push_back(idx[k]);
  }
  std::stable_sort(keep.begin(), keep.end(), [&](int a, int b) {
    return cands[a].score != cands[b].score ? cands[a].score > cands[b].score : a < b;
  });
  if (max_dets > 0 && static_cast<int>(keep.size()) > max_dets) keep.resize(max_dets);
  return keep;
}

std::string RewriteDarknetCfg(const std::string& cfg, float thresh, cv::Size* net_size) {
  std::istringstream in(cfg);
  std::string line, out, section;
  int width = 0, height = 0;
  while (std::getline(in, line)) {
    std::string t = Trim(line);
    if (!t.empty() && t.front() == '[') {
      section = t;
      out += line + "\n";
      if (section == "[yolo]" || section == "[region]") out += fmt::format("thresh = {}\n", thresh);
      continue;
    }
    size_t eq = t.find('=');
    std::string key = eq == std::string::npos ? "" : Trim(t.substr(0, eq));
    if ((section == "[yolo]" || section == "[region]") && key == "thresh") continue;  // replaced above
    if (section == "[net]" || section == "[network]") {
      try {
        if (key == "width") width = std::stoi(t.substr(eq + 1));
        if (key == "height") height = std::stoi(t.substr(eq + 1));
      } catch (const std::exception&) {
      }
    }
    out += line + "\n";
  }
  if (net_size) *net_size = cv::Size(width, height);
  return out;
}

}  // namespace vitrine::detect
