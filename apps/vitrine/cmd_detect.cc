// vitrine detect, vitrine dataset convert|filter, vitrine eval detect.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/detect/box_fusion.h"
#include "vitrine/detect/classes.h"
#include "vitrine/detect/dataset.h"
#include "vitrine/detect/detect_run.h"
#include "vitrine/detect/model_description.h"
#include "vitrine/detect/models.h"
#include "vitrine/eval/detection_eval.h"
#include "vitrine/eval/detection_sweep.h"

namespace vitrine::app {

namespace {

// "interest" uses --class-config when given.
std::vector<int> ResolveClasses(const std::string& spec, const std::string& class_config, const eval::CocoDataset* ds) {
  if (spec == "interest" && !class_config.empty()) return detect::LoadClassConfig(class_config).CategoryIds();
  return detect::ParseClassList(spec, ds);
}

void AddDetectCommand(CLI::App& app) {
  auto* cmd = app.add_subcommand("detect", "Detect objects in images or a video; write COCO results JSON");
  struct Args {
    std::vector<std::string> inputs;
    std::string cfg, weights, onnx, names, output, annotated, gt, classes = "interest", class_config;
    std::string resize = "auto", layout = "auto";
    int input_size = 0, batch = 1, threads = 0, tiles = 0, max_dets = 100, stride = 1;
    float conf = 0.25f, nms = 0.45f;
    bool flip = false;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("inputs", a->inputs, "Images (globs allowed) or one video file")->required();
  cmd->add_option("--model", a->cfg,
                  "Model description (model.json or its folder; default: the shipped YOLOX-Nano at 640), or a Darknet .cfg");
  cmd->add_option("--weights", a->weights, "Darknet .weights (with --model CFG)");
  cmd->add_option("--onnx", a->onnx, "ONNX model: with the description beside it, else a YOLO v5/v7/v8 export by output shape");
  cmd->add_option("--names", a->names, "Class names file for a non-COCO model (one a line)");
  cmd->add_option("--input-size", a->input_size, "Network input side in pixels, multiple of 32 (default: the model's)");
  cmd->add_option("--resize", a->resize,
                  "auto | stretch | letterbox | letterbox_top_left (auto: the description's, else stretch for darknet, letterbox for ONNX)")
      ->check(CLI::IsMember({"auto", "stretch", "letterbox", "letterbox_top_left"}));
  cmd->add_option("--layout", a->layout, "Output layout: auto | darknet | v5 | v7 | v8 | e2e | picodet | yolox");
  CLI::Option* conf_opt = cmd->add_option(
      "--conf", a->conf, "Score threshold for every class (default: thresholds fitted for the model in the class config, else the model's)");
  cmd->add_option("--nms", a->nms, "Class-wise NMS IoU threshold")->capture_default_str();
  cmd->add_option("--max-dets", a->max_dets, "Detections kept per image")->capture_default_str();
  cmd->add_option("--classes", a->classes, "interest (the office classes) | all | comma-separated COCO names/ids")
      ->capture_default_str();
  cmd->add_option("--class-config", a->class_config, "Classes of interest + mobility (YAML/JSON)");
  cmd->add_flag("--flip", a->flip, "Test-time augmentation: also detect on the mirrored image");
  cmd->add_option("--tiles", a->tiles, "Test-time tiling: also detect on an N x N grid of overlapping tiles");
  cmd->add_option("--batch", a->batch, "Images per forward pass")->capture_default_str();
  cmd->add_option("--threads", a->threads, "OpenCV threads (0 = default)");
  cmd->add_option("--gt", a->gt, "COCO instances JSON to take image ids from (by file name)");
  cmd->add_option("--video-stride", a->stride, "Video: every n-th frame");
  cmd->add_option("-o,--output", a->output, "COCO results JSON")->required();
  cmd->add_option("--annotated", a->annotated, "Folder for annotated images");
  cmd->callback([a, conf_opt] {
    detect::DetectRunOptions o;
    o.detector = detect::ResolveModel(a->cfg, a->weights, a->onnx);
    if (!a->names.empty()) o.detector.names = a->names;
    if (a->input_size != 0) o.detector.input_size = {a->input_size, a->input_size};
    if (a->resize != "auto")
      o.detector.resize = a->resize == "stretch"     ? detect::ResizeMode::kStretch
                          : a->resize == "letterbox" ? detect::ResizeMode::kLetterbox
                                                     : detect::ResizeMode::kLetterboxTopLeft;
    if (a->layout != "auto") o.detector.layout = detect::ParseLayout(a->layout);
    const std::vector<eval::CocoCategory> model_classes = detect::ModelClasses(o.detector);
    // Operating point: --conf when given, else thresholds fitted for this model (at its own input size), else
    // the model's own.
    if (conf_opt->count() > 0) {
      o.detector.conf_threshold = a->conf;
    } else if (detect::ApplyFittedThresholds(o.detector, detect::LoadClassConfigOrDefault(a->class_config))) {
      spdlog::info("score thresholds fitted for {} (from {})", o.detector.model_name,
                   a->class_config.empty() ? detect::ShippedClassConfigPath().string() : a->class_config);
    }
    o.detector.nms_threshold = a->nms;
    o.detector.max_detections = a->max_dets;
    o.detector.flip_tta = a->flip;
    o.detector.tiles = a->tiles;
    o.detector.threads = a->threads;
    if (a->classes != "all") {
      // Class indices of the model for the chosen COCO ids.
      std::vector<int> ids = ResolveClasses(a->classes, a->class_config, nullptr);
      for (int id : ids)
        for (size_t i = 0; i < model_classes.size(); ++i)
          if (model_classes[i].id == id) o.detector.keep_classes.push_back(static_cast<int>(i));
      if (o.detector.keep_classes.empty()) throw OptionsError("none of the chosen classes is a class of the model");
    }
    o.inputs = a->inputs;
    o.output = a->output;
    o.annotated_dir = a->annotated;
    o.ground_truth = a->gt;
    o.batch = a->batch;
    o.video_stride = a->stride;
    auto s = detect::RunDetection(o);
    spdlog::info("{} image(s), {} detection(s) in {:.2f} s ({:.1f} images/s) -> {}", s.images, s.detections, s.seconds,
                 s.images / std::max(1e-9, s.seconds), a->output);
  });
}

void AddEvalDetectCommand(CLI::App& app) {
  CLI::App* eval_cmd = GetOrAddSubcommand(app, "eval", "Evaluate results against ground truth");
  auto* cmd = eval_cmd->add_subcommand("detect", "COCO-style detection metrics (pycocotools rules) + P/R/F1, mean IoU, confusion");
  struct Args {
    std::string gt, pred, classes = "all", class_config, output, save_thresholds, model_name;
    double score = 0.25, iou = 0.5;
    bool sweep = false, fit = false;
    int folds = 5, min_support = 8;
    uint32_t seed = 1;
  };
  auto a = std::make_shared<Args>();
  cmd->add_option("--gt", a->gt, "Ground truth: COCO instances JSON")->required();
  cmd->add_option("--pred", a->pred, "Detections: COCO results JSON")->required();
  cmd->add_option("--score", a->score, "Score threshold for precision/recall/F1/confusion")->capture_default_str();
  cmd->add_option("--iou", a->iou, "IoU for a match in those figures")->capture_default_str();
  cmd->add_option("--classes", a->classes, "all | interest | comma-separated names/ids")->capture_default_str();
  cmd->add_option("--class-config", a->class_config, "Classes of interest (YAML/JSON) for --classes interest");
  cmd->add_option("-o,--output", a->output, "Also write the report as JSON");
  cmd->add_flag("--sweep", a->sweep, "Print P/R/F1 over score thresholds 0.05..0.95 (and each class's best)");
  cmd->add_flag("--fit-thresholds", a->fit,
                "Fit per-class score thresholds (max. overall F1) on these images; print k-fold cross-validated F1");
  cmd->add_option("--folds", a->folds, "Cross-validation folds over images (with --sweep / --fit-thresholds)")
      ->capture_default_str();
  cmd->add_option("--min-support", a->min_support, "Classes with fewer GT keep the global threshold")->capture_default_str();
  cmd->add_option("--seed", a->seed, "Seed of the fold assignment")->capture_default_str();
  cmd->add_option("--save-thresholds", a->save_thresholds,
                  "Class config (YAML/JSON) to store the fitted thresholds in, under --model-name (the file is created or updated)");
  cmd->add_option("--model-name", a->model_name, "Model the thresholds are for (its description's \"name\")");
  cmd->callback([a] {
    if (!a->save_thresholds.empty() && a->model_name.empty()) throw OptionsError("--save-thresholds needs --model-name");
    if (!a->save_thresholds.empty() && !a->fit) throw OptionsError("--save-thresholds needs --fit-thresholds");
    if (a->min_support < 0) throw OptionsError(fmt::format("--min-support must be >= 0, got {}", a->min_support));
    eval::CocoDataset gt = eval::ReadCocoDataset(a->gt);
    auto dets = eval::ReadCocoResults(a->pred);
    eval::DetectionEvalOptions o;
    o.category_ids = ResolveClasses(a->classes, a->class_config, &gt);
    o.score_threshold = a->score;
    o.match_iou = a->iou;
    o.ground_truth_name = a->gt;
    o.detections_name = a->pred;
    auto r = eval::EvaluateDetections(gt, dets, o);
    fmt::print("{}", eval::FormatDetectionReport(r));
    if (!a->output.empty()) WriteFileAtomically(a->output, eval::DetectionReportToJson(r));
    if (!a->sweep && !a->fit) return;
    const eval::MatchTable table = eval::MatchDetections(gt, dets, o.category_ids, a->iou, a->pred);
    if (a->sweep) {
      std::vector<float> grid;
      for (int i = 1; i <= 19; ++i) grid.push_back(i * 0.05f);
      fmt::print("\nP/R/F1 over score thresholds (IoU >= {:.2f}), on all {} images:\n\n{}", a->iou, table.image_ids.size(),
                 eval::FormatSweep(table, eval::SweepThresholds(table, grid)));
    }
    eval::FitOptions fo;
    fo.min_support = a->min_support;
    eval::FitOptions global = fo;
    global.per_class = false;
    const eval::CrossValidation cv_global = eval::CrossValidateThresholds(table, global, a->folds, a->seed);
    const eval::CrossValidation cv_class = eval::CrossValidateThresholds(table, fo, a->folds, a->seed);
    fmt::print("\n{}", eval::FormatCrossValidation(table, cv_global, cv_class));
    if (!a->fit) return;
    // Per-class thresholds only where cross-validation says they generalise better than one for all.
    const bool per_class = cv_class.pooled.f1() > cv_global.pooled.f1();
    const std::vector<float> thr = eval::FitThresholds(table, per_class ? fo : global);
    fmt::print("\nCross-validated F1: {:.3f} with one threshold, {:.3f} per class: {} fitted on all {} images.\n",
               cv_global.pooled.f1(), cv_class.pooled.f1(), per_class ? "per-class thresholds" : "one threshold",
               table.image_ids.size());
    fmt::print("\n{}", eval::FormatThresholds(table, thr, eval::Total(eval::CountAt(table, thr))));
    if (a->save_thresholds.empty()) return;
    std::error_code ec;
    detect::ClassConfig cfg = std::filesystem::exists(a->save_thresholds, ec) ? detect::LoadClassConfig(a->save_thresholds)
                                                                              : detect::DefaultClassConfig();
    const float global_thr = eval::FitThresholds(table, global)[0];
    detect::ModelThresholds mt;
    mt.default_threshold = global_thr;
    if (per_class)
      for (size_t k = 0; k < thr.size(); ++k) mt.per_class[table.category_ids[k]] = thr[k];
    cfg.score_thresholds[a->model_name] = mt;
    detect::SaveClassConfig(a->save_thresholds, cfg);
    spdlog::info("thresholds for {} -> {}", a->model_name, a->save_thresholds);
  });
}

void AddDatasetCommands(CLI::App& app) {
  CLI::App* ds = GetOrAddSubcommand(app, "dataset", "Annotation datasets: convert formats, filter classes, fuse results");
  {
    auto* cmd = ds->add_subcommand("fuse", "Ensemble: weighted box fusion of COCO results JSONs of several models");
    struct Args {
      std::vector<std::string> inputs;
      std::vector<float> weights;
      std::string out;
      float iou = 0.55f, nms = 0.45f;
    };
    auto a = std::make_shared<Args>();
    cmd->add_option("inputs", a->inputs, "COCO results JSONs (two or more)")->required();
    cmd->add_option("-o,--output", a->out, "Fused COCO results JSON")->required();
    cmd->add_option("--weights", a->weights, "Weight per input (default: equal)")->delimiter(',');
    cmd->add_option("--fusion-iou", a->iou, "IoU for boxes of different models to be fused")->capture_default_str();
    cmd->add_option("--nms", a->nms, "Class-wise NMS within each input first (0: none)")->capture_default_str();
    cmd->callback([a] {
      if (a->inputs.size() < 2) throw OptionsError("dataset fuse needs two or more results JSONs");
      std::vector<std::vector<eval::CocoAnnotation>> results;
      for (const auto& f : a->inputs) results.push_back(eval::ReadCocoResults(f));
      detect::FusionOptions o;
      o.iou_threshold = a->iou;
      o.nms_threshold = a->nms;
      o.weights = a->weights;
      const auto fused = detect::FuseResults(results, o);
      eval::WriteCocoResults(a->out, fused);
      spdlog::info("{} input(s) -> {} fused detection(s) -> {}", results.size(), fused.size(), a->out);
    });
  }
  {
    auto* cmd = ds->add_subcommand("convert", "Convert between COCO JSON, YOLO txt folders and CVAT XML (images 1.1)");
    struct Args {
      std::string in, out, from, to, images;
    };
    auto a = std::make_shared<Args>();
    cmd->add_option("input", a->in, "Input: .json (COCO), .xml (CVAT) or a folder (YOLO)")->required();
    cmd->add_option("output", a->out, "Output: .json, .xml or a folder")->required();
    cmd->add_option("--from", a->from, "coco | yolo | cvat (default: from the input path)");
    cmd->add_option("--to", a->to, "coco | yolo | cvat (default: from the output path)");
    cmd->add_option("--images", a->images, "YOLO input: folder with the images (sizes, file names); default the labels folder");
    cmd->callback([a] {
      auto from = a->from.empty() ? detect::GuessDatasetFormat(a->in) : detect::ParseDatasetFormat(a->from);
      auto to = a->to.empty() ? detect::GuessDatasetFormat(a->out) : detect::ParseDatasetFormat(a->to);
      eval::CocoDataset d = detect::ReadDataset(a->in, from, a->images);
      detect::WriteDataset(a->out, to, d);
      spdlog::info("{} image(s), {} box(es), {} class(es) -> {}", d.images.size(), d.annotations.size(),
                   d.categories.size(), a->out);
    });
  }
  {
    auto* cmd = ds->add_subcommand("filter", "Keep only chosen classes of a COCO instances JSON");
    struct Args {
      std::string in, out, classes = "interest", class_config;
      bool drop_empty = false, remap = false;
    };
    auto a = std::make_shared<Args>();
    cmd->add_option("input", a->in, "COCO instances JSON")->required();
    cmd->add_option("-o,--output", a->out, "Filtered COCO JSON")->required();
    cmd->add_option("--classes", a->classes, "interest | comma-separated names/ids")->capture_default_str();
    cmd->add_option("--class-config", a->class_config, "Classes of interest (YAML/JSON)");
    cmd->add_flag("--drop-empty", a->drop_empty, "Drop images left without annotations");
    cmd->add_flag("--remap-ids", a->remap, "Renumber the kept categories 1..n");
    cmd->callback([a] {
      eval::CocoDataset d = eval::ReadCocoDataset(a->in);
      detect::FilterOptions o;
      o.category_ids = ResolveClasses(a->classes, a->class_config, &d);
      if (o.category_ids.empty()) throw OptionsError("give the classes to keep");
      o.drop_empty_images = a->drop_empty;
      o.remap_ids = a->remap;
      eval::CocoDataset f = detect::FilterDataset(d, o);
      eval::WriteCocoDataset(a->out, f);
      spdlog::info("kept {} of {} annotation(s), {} image(s), {} class(es) -> {}", f.annotations.size(),
                   d.annotations.size(), f.images.size(), f.categories.size(), a->out);
    });
  }
}

}  // namespace

void RegisterDetectCommands(CLI::App& app) {
  AddDetectCommand(app);
  AddEvalDetectCommand(app);
  AddDatasetCommands(app);
}

}  // namespace vitrine::app
