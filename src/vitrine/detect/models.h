#pragma once
// Where the model shipped with Vitrine lives, and detector options for a model
// the user names (a description, a Darknet cfg + weights, or an ONNX file).
#include <filesystem>
#include <string>

#include "vitrine/detect/detector.h"

namespace vitrine::detect {

// data/models of the source tree, or $VITRINE_MODEL_DIR when set.
std::filesystem::path DefaultModelDir();

// The shipped default model, read from its description in DefaultModelDir().
DetectorOptions DefaultModelOptions();
// The shipped Yolo-Fastest 1.1 (320x320, public domain): the fast fallback.
DetectorOptions FastModelOptions();

// Options for the model a command names:
//  - `model` a description (.json, or a folder with model.json), or a Darknet .cfg with `weights`;
//  - `onnx` an ONNX file: decoded with the description beside it (<stem>.json, or the folder's
//    model.json when it names this file) when there is one, else by output shape (YOLO v5/v7/v8/e2e);
//  - neither: the shipped default.
// Throws OptionsError for a contradictory choice, InputError for unreadable files.
DetectorOptions ResolveModel(const std::string& model, const std::string& weights, const std::string& onnx);

}  // namespace vitrine::detect
