#pragma once
// Decoders for anchor-free detector heads that are not a YOLO row layout:
// PicoDet (one class-score and one distance-distribution tensor per stride,
// GFL-style integral regression) and YOLOX (one raw grid tensor over all strides).
// Kept apart from the network so that both are testable on synthetic tensors.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "vitrine/detect/yolo_decode.h"

namespace vitrine::detect {

// PicoDet: `outputs` holds, for every stride, a class-score tensor [B, N_s, C]
// (sigmoid already applied) and a distance tensor [B, N_s, 4 * (reg_max + 1)]
// (logits of the left/top/right/bottom bins), in any order: tensors are paired
// by N_s, the stride is the one of `strides` whose grid over `input` has N_s
// cells. Anchor point of cell (x, y): ((x + 0.5) s, (y + 0.5) s); each side's
// distance is the softmax expectation over its bins, times s. Boxes are clipped
// to the input. Throws InputError naming `what` when the tensors do not fit.
std::vector<Candidate> DecodePicoDet(const std::vector<cv::Mat>& outputs, cv::Size input, const std::vector<int>& strides,
                                     int reg_max, float conf_threshold, int num_classes, int batch_size, int batch_index,
                                     const std::string& what = "model output");

// YOLOX: one tensor [B, sum_s N_s, 5 + C] of raw head outputs for `strides` in
// that order (row-major grid per stride): centre = (o[0:2] + cell) s, size =
// exp(o[2:4]) s, objectness and class scores already sigmoid, score = obj * cls.
std::vector<Candidate> DecodeYoloX(const cv::Mat& output, cv::Size input, const std::vector<int>& strides,
                                   float conf_threshold, int num_classes, int batch_size, int batch_index,
                                   const std::string& what = "model output");

// Cells of a stride-`s` grid over `input` (ceil division, as the heads pad).
int GridCells(cv::Size input, int stride);

}  // namespace vitrine::detect
