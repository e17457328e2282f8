#pragma once
// A detector model described by a small JSON file beside it (model.json), so that
// another export of the same family can be dropped in without code:
//
//   {
//     "format": "vitrine-detector 1",
//     "name": "picodet-s-416",                       // names fitted score thresholds
//     "onnx": "picodet_s_416_coco.onnx",             // or "darknet": {"cfg": ..., "weights": ...}
//     "decoder": "picodet",                          // darknet | v5 | v7 | v8 | e2e | picodet | yolox
//     "input": {"width": 416, "height": 416,
//               "resize": "stretch",                 // stretch | letterbox | letterbox_top_left
//               "interpolation": "cubic",            // nearest | linear | cubic | area
//               "channels": "rgb",                   // rgb | bgr (order the network expects)
//               "scale": 0.00392156862745098,        // v = (pixel * scale - mean) / std
//               "mean": [0.485, 0.456, 0.406], "std": [0.229, 0.224, 0.225],
//               "pad_value": 114},                   // letterbox border (pixel units)
//     "strides": [8, 16, 32, 64], "reg_max": 7,      // anchor-free heads
//     "classes": "coco80",                           // or "names": "coco.names" (one a line)
//     "num_classes": 80,                             // optional check against the classes
//     "score_threshold": 0.35,                       // default operating point
//     "license": "LICENSE"
//   }
//
// File names are relative to the description. Fields other than name, a model file
// and decoder are optional.
#include <filesystem>
#include <string>
#include <vector>

#include "vitrine/detect/classes.h"
#include "vitrine/detect/detector.h"

namespace vitrine::detect {

// Reads a description (a .json file, or a folder holding model.json). Throws InputError
// naming the file and the field for anything missing, mistyped or out of range, and
// when a referenced model file is missing.
DetectorOptions ReadModelDescription(const std::filesystem::path& path);
// The same from text; `path` is where relative file names are resolved and what errors name.
DetectorOptions ParseModelDescription(const std::string& text, const std::filesystem::path& path);

// True for a path that names a description (.json, or a folder with model.json).
bool IsModelDescription(const std::filesystem::path& path);

// Score thresholds fitted for the model `options.model_name` in `config` (per class of
// interest, default for the rest of the model's classes) as per-class thresholds.
// Returns false (options unchanged) when the config has none for that model, or when the
// input size was changed from the description's (the thresholds were fitted at that size).
bool ApplyFittedThresholds(DetectorOptions& options, const ClassConfig& config);

}  // namespace vitrine::detect
