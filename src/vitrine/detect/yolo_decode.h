#pragma once
// Decoding of YOLO network outputs into candidate boxes, by output layout, plus
// the geometry of the input resize (plain stretch or letterbox) and class-wise NMS.
// Kept apart from the network so every layout is testable on synthetic tensors.
#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace vitrine::detect {

enum class OutputLayout {
  kAuto,          // decided from the tensor shape (and the class count)
  kDarknet,       // OpenCV's darknet [yolo]/[region] layer: rows [cx, cy, w, h, obj, C class scores], normalised to
                  // the input, class scores already multiplied by objectness
  kYoloV5,        // YOLOv5 / YOLOv7 ONNX: [B, N, 5 + C], pixels of the input, score = obj * class
  kYoloV8,        // YOLOv8 ONNX: [B, 4 + C, N] (channels first), pixels of the input, score = class, no objectness
  kYoloEndToEnd,  // YOLOv7 export with NMS inside: [N, 7] rows [batch, x0, y0, x1, y1, class, score], pixels
  kPicoDet,       // PicoDet: per stride [B, N, C] class scores + [B, N, 4 (reg_max + 1)] distance bins (anchor_free_decode.h)
  kYoloX,         // YOLOX: [B, N, 5 + C] raw grid head over all strides (anchor_free_decode.h)
};

const char* LayoutName(OutputLayout layout);
// "[1, 3549, 85]": a tensor's shape for messages.
std::string TensorShape(const cv::Mat& tensor);
OutputLayout ParseLayout(const std::string& name);  // auto|darknet|v5|v7|v8|e2e|picodet|yolox; throws OptionsError

// Picks the layout of one output tensor. `num_classes` (> 0) disambiguates
// [B, N, 5 + C] from [B, 4 + C, N]. Throws InputError naming `what` when the shape
// fits no layout.
OutputLayout DetectLayout(const cv::Mat& output, int num_classes, const std::string& what = "model output");

// A box in network-input pixels (x, y, w, h) before mapping back to the image.
struct Candidate {
  cv::Rect2f box;
  int class_index = 0;
  float score = 0;
  int batch_index = 0;
};

// Decodes image `batch_index` of `output` (its rows for that image) and keeps
// candidates with score >= conf_threshold. `input_size` = network input (w, h)
// for denormalising darknet boxes. Throws InputError when the shape does not
// match `layout` or the class count.
std::vector<Candidate> DecodeOutput(const cv::Mat& output, OutputLayout layout, cv::Size input_size,
                                    float conf_threshold, int num_classes, int batch_size = 1, int batch_index = 0);

// Mapping between image pixels and network-input pixels.
struct InputTransform {
  double scale_x = 1, scale_y = 1;  // input = image * scale + pad
  double pad_x = 0, pad_y = 0;
  cv::Size image_size, input_size;
  static InputTransform Stretch(cv::Size image, cv::Size input);
  // Same scale on both axes, centred, padded (YOLOv5/v8 style).
  static InputTransform Letterbox(cv::Size image, cv::Size input);
  // Same scale on both axes, image at the top-left corner, padded right/bottom (YOLOX style).
  static InputTransform LetterboxTopLeft(cv::Size image, cv::Size input);
  cv::Rect2f ToImage(const cv::Rect2f& input_box, bool clip = true) const;
};

// Resizes `bgr` into the network input as `t` says (letterbox pad value `pad`),
// with cv::resize's `interpolation`.
cv::Mat ApplyInputTransform(const cv::Mat& bgr, const InputTransform& t, int interpolation = 1 /* cv::INTER_LINEAR */,
                            double pad = 114);

// Class-wise NMS (cv::dnn::NMSBoxes once per class), then the `max_detections`
// best by score (0 = all). Returns indices into `candidates`, best first.
std::vector<int> ClassWiseNms(const std::vector<Candidate>& candidates, float iou_threshold, int max_detections);

// Returns `cfg` with `thresh = <thresh>` in every [yolo] and [region] section
// (replacing any given), so that OpenCV's importer does not zero class scores
// <= 0.2 (its default) before our own threshold. Also reads [net] width/height.
std::string RewriteDarknetCfg(const std::string& cfg, float thresh, cv::Size* net_size = nullptr);

}  // namespace vitrine::detect
