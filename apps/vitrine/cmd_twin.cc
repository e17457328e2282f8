// vitrine mapping synth|tum|fit|eval|predict, vitrine yaw eval|estimate, vitrine twin simulate|run.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <optional>
#include <cmath>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/mapping/evaluation.h"
#include "vitrine/mapping/mapping_data.h"
#include "vitrine/mapping/mapping_model.h"
#include "vitrine/pose/yaw_estimator.h"
#include "vitrine/pose/yaw_evaluation.h"
#include "vitrine/pose/yaw_synthetic.h"
#include "vitrine/twin/office_simulation.h"
#include "vitrine/twin/twin_pipeline.h"
#include "vitrine/twin/twin_run.h"
#include "vitrine/pose/plane_camera_io.h"
#include "vitrine/detect/models.h"
#include "vitrine/core/progress.h"
#include "vitrine/twin/twin_sink.h"
#include "vitrine/twin/twin_state.h"

namespace vitrine::app {
namespace {

void RegisterMapping(CLI::App& app) {
  CLI::App* mapping = GetOrAddSubcommand(app, "mapping", "Image -> floor-plan mapping models (fit, cross-validate, data)");

  {
    auto* cmd = mapping->add_subcommand("synth", "Synthetic correspondences: fixed camera over a floor, detector-like noise");
    auto o = std::make_shared<mapping::SyntheticFloorOptions>();
    auto out = std::make_shared<std::string>();
    cmd->add_option("-o,--output", *out, "CSV to write (u,v,X,Y)")->required();
    cmd->add_option("--points", o->num_points, "Number of correspondences")->capture_default_str();
    cmd->add_option("--noise-px", o->noise_px, "Gaussian noise on the detected bottom centre (px)")->capture_default_str();
    cmd->add_option("--outliers", o->outlier_fraction, "Fraction of gross detector errors")->capture_default_str();
    cmd->add_option("--outlier-px", o->outlier_px, "Gross errors are uniform within +- this (px)")->capture_default_str();
    cmd->add_option("--camera-height", o->camera_height, "Camera height above the floor (m)")->capture_default_str();
    cmd->add_option("--pitch", o->pitch_deg, "Optical axis below the horizontal (deg)")->capture_default_str();
    cmd->add_option("--max-range", o->max_range, "Farthest floor point used (m)")->capture_default_str();
    cmd->add_option("--seed", o->seed, "Random seed")->capture_default_str();
    cmd->callback([o, out] {
      const auto floor = mapping::GenerateSyntheticFloor(*o);
      mapping::WriteCorrespondencesCsv(*out, floor.data);
      spdlog::info("wrote {} correspondences to {}", floor.data.size(), *out);
    });
  }
  {
    auto* cmd = mapping->add_subcommand("tum", "Correspondences from a TUM RGB-D frame: depth + ground-truth pose -> dominant horizontal plane");
    auto o = std::make_shared<mapping::RgbdPlaneOptions>();
    auto dir = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    cmd->add_option("dataset", *dir, "TUM folder (meta.json, rgb.txt, depth.txt, groundtruth.txt)")->required();
    cmd->add_option("-o,--output", *out, "CSV to write (u,v,X,Y)")->required();
    cmd->add_option("--frame", o->frame, "Index in rgb.txt (-1: first frame with depth and ground truth)")->capture_default_str();
    cmd->add_option("--points", o->max_points, "Plane pixels to keep (seeded subsample)")->capture_default_str();
    cmd->add_option("--max-depth", o->max_depth, "Ignore depth beyond this (m)")->capture_default_str();
    cmd->add_option("--plane-threshold", o->ransac_threshold, "RANSAC point-to-plane threshold (m)")->capture_default_str();
    cmd->add_option("--max-tilt", o->max_tilt_deg, "Plane normal vs. world vertical (deg)")->capture_default_str();
    cmd->add_option("--seed", o->seed, "Random seed")->capture_default_str();
    cmd->callback([o, dir, out] {
      const auto r = mapping::ExtractRgbdPlaneCorrespondences(*dir, *o);
      mapping::WriteCorrespondencesCsv(*out, r.data);
      spdlog::info("{}: plane at z = {:.3f} m (normal {:.3f} {:.3f} {:.3f}), {} inliers of {} depth pixels, rms {:.1f} mm; wrote {} rows to {}", r.rgb_file, r.height,
                   r.normal.x(), r.normal.y(), r.normal.z(), r.inliers, r.valid_pixels, 1000 * r.rms_distance, r.data.size(), *out);
    });
  }

  auto model_options = std::make_shared<mapping::MappingModelOptions>();
  auto add_model_options = [model_options](CLI::App* cmd) {
    cmd->add_option("--mlp-epochs", model_options->mlp.epochs, "MLP: Adam steps")->capture_default_str();
    cmd->add_option("--mlp-seed", model_options->mlp.seed, "MLP: initialisation seed")->capture_default_str();
    cmd->add_option("--ransac-threshold", model_options->homography.ransac_threshold, "Homography: RANSAC inlier distance (floor units)")->capture_default_str();
    cmd->add_option("--svr-c", model_options->svr_rbf.c, "SVR (RBF): C")->capture_default_str();
    cmd->add_option("--svr-gamma", model_options->svr_rbf.gamma, "SVR (RBF): gamma")->capture_default_str();
  };
  {
    auto* cmd = mapping->add_subcommand("fit", "Fit one model on correspondences and save it as JSON");
    auto name = std::make_shared<std::string>("homography");
    auto csv = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    cmd->add_option("--model", *name, "poly1 poly2 poly3 svr_rbf svr_poly mlp homography")->capture_default_str();
    auto camera = std::make_shared<std::string>();
    cmd->add_option("--csv", *csv, "Correspondences (u,v,X,Y)");
    cmd->add_option("--plane-camera", *camera, "Instead of --csv: the calibrated homography from the camera w.r.t. the floor (JSON)");
    cmd->add_option("-o,--output", *out, "Model JSON to write")->required();
    add_model_options(cmd);
    cmd->callback([name, csv, out, model_options, camera] {
      if (csv->empty() == camera->empty()) throw OptionsError("give either --csv (fit on correspondences) or --plane-camera (calibrated homography)");
      if (!camera->empty()) {
        if (*name != "homography") throw OptionsError("--plane-camera gives a homography: use --model homography");
        const pose::PlaneCamera g = pose::ReadPlaneCamera(*camera);
        mapping::HomographyFromCamera(g.camera, g.plane_from_camera)->Save(*out);
        spdlog::info("calibrated homography from {} -> {}", *camera, *out);
        return;
      }
      const auto data = mapping::ReadCorrespondencesCsv(*csv);
      auto model = mapping::CreateMappingModel(*name, *model_options);
      model->Fit(data);
      const auto s = mapping::ComputeErrorStats(data, model->PredictAll(data));
      model->Save(*out);
      spdlog::info("{} fitted on {} rows: training error mean {:.4f}, max {:.4f}, R^2 {:.6f}; saved {}", *name, data.size(), s.mean, s.max, s.r2, *out);
    });
  }
  {
    auto* cmd = mapping->add_subcommand("predict", "Map pixels to the floor with a saved model");
    auto model_path = std::make_shared<std::string>();
    auto csv = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    cmd->add_option("--model-file", *model_path, "Model JSON from 'mapping fit'")->required();
    cmd->add_option("--csv", *csv, "CSV with u,v,X,Y (X,Y are compared when present)")->required();
    cmd->add_option("-o,--output", *out, "CSV to write: u,v,X,Y predicted")->required();
    cmd->callback([model_path, csv, out] {
      const auto model = mapping::LoadMappingModel(*model_path);
      const auto data = mapping::ReadCorrespondencesCsv(*csv);
      mapping::Correspondences pred = data;
      const auto p = model->PredictAll(data);
      for (std::size_t i = 0; i < p.size(); ++i) pred[i].floor = p[i];
      mapping::WriteCorrespondencesCsv(*out, pred);
      const auto s = mapping::ComputeErrorStats(data, p);
      spdlog::info("{} on {} rows: mean error {:.4f}, max {:.4f}, R^2 {:.6f}; wrote {}", model->Name(), data.size(), s.mean, s.max, s.r2, *out);
    });
  }
  {
    auto* cmd = mapping->add_subcommand("eval", "k-fold cross-validation of mapping models: table + scatter plots");
    auto csv = std::make_shared<std::string>();
    auto models = std::make_shared<std::string>("all");
    auto cv = std::make_shared<mapping::CrossValidationOptions>();
    auto plot = std::make_shared<std::string>();
    auto table = std::make_shared<std::string>();
    auto unit = std::make_shared<std::string>("m");
    cmd->add_option("--csv", *csv, "Correspondences (u,v,X,Y)")->required();
    cmd->add_option("--models", *models, "Comma-separated model names or 'all'")->capture_default_str();
    cmd->add_option("--folds", cv->folds, "Cross-validation folds")->capture_default_str();
    cmd->add_option("--seed", cv->seed, "Fold shuffling seed")->capture_default_str();
    cmd->add_option("--train-size", cv->max_train, "Train each fold on only N rows (a handful of floor markers); 0: all")->capture_default_str();
    cmd->add_option("--plot", *plot, "Scatter plots (predicted vs true on the floor plan), PNG");
    cmd->add_option("--table", *table, "Also write the Markdown table here");
    cmd->add_option("--unit", *unit, "Floor unit shown in the table")->capture_default_str();
    add_model_options(cmd);
    cmd->callback([=] {
      const auto data = mapping::ReadCorrespondencesCsv(*csv);
      const auto names = *models == "all" ? mapping::MappingModelNames() : SplitList(*models);
      const auto scores = mapping::CrossValidate(data, names, *model_options, *cv);
      const std::string text = fmt::format("{}-fold cross-validation on {} ({} rows)\n\n{}", cv->folds, *csv, data.size(), mapping::FormatScoreTable(scores, *unit));
      std::cout << text << std::flush;
      if (!table->empty()) WriteFileAtomically(*table, text);
      if (!plot->empty()) {
        WriteImage(*plot, mapping::RenderScatterPlots(data, scores));
        spdlog::info("wrote {}", *plot);
      }
    });
  }
}

pose::YawOptions::Segmentation ParseSegmentation(const std::string& s) {
  if (s == "grabcut") return pose::YawOptions::Segmentation::kGrabCut;
  if (s == "otsu") return pose::YawOptions::Segmentation::kOtsu;
  if (s == "adaptive") return pose::YawOptions::Segmentation::kAdaptive;
  throw OptionsError(fmt::format("unknown segmentation '{}' (grabcut, otsu, adaptive)", s));
}


void RegisterYaw(CLI::App& app) {
  CLI::App* yaw = GetOrAddSubcommand(app, "yaw", "Yaw of box-like objects (keyboard, laptop, monitor) from detection boxes");
  auto segmentation = std::make_shared<std::string>("grabcut");
  auto yo = std::make_shared<pose::YawOptions>();
  auto add_yaw_options = [=](CLI::App* cmd) {
    cmd->add_option("--segmentation", *segmentation, "grabcut, otsu or adaptive")->capture_default_str();
    cmd->add_option("--margin", yo->roi_margin, "ROI margin around the box (fraction)")->capture_default_str();
    cmd->add_option("--sharpen", yo->sharpen_amount, "Unsharp-mask gain (0: off)")->capture_default_str();
    cmd->add_option("--view-size", yo->rectified_size, "Longest side of the rectified ROI view (px)")->capture_default_str();
    cmd->add_flag("!--no-refine", yo->refine, "Use the minimum-area rectangle's angle without edge refinement");
  };
  {
    auto* cmd = yaw->add_subcommand("eval", "Accuracy on rendered scenes with known yaw: table, error histogram, examples");
    auto n = std::make_shared<int>(200);
    auto so = std::make_shared<pose::YawSceneOptions>();
    auto out = std::make_shared<std::string>();
    auto classes = std::make_shared<std::string>("keyboard,laptop,monitor");
    auto examples = std::make_shared<int>(6);
    auto threads = std::make_shared<int>(0);
    cmd->add_option("--synthetic", *n, "Number of rendered scenes")->capture_default_str();
    cmd->add_option("--seed", so->seed, "Scene seed")->capture_default_str();
    cmd->add_option("--classes", *classes, "Object kinds to render")->capture_default_str();
    cmd->add_option("--clutter", so->max_clutter, "Max clutter items per scene")->capture_default_str();
    cmd->add_option("--noise", so->noise_sigma, "Sensor noise sigma (grey levels)")->capture_default_str();
    cmd->add_option("--box-jitter", so->box_jitter, "Detector-like box noise (fraction of size)")->capture_default_str();
    cmd->add_option("-o,--output", *out, "Folder for table.md, rows.csv, error_histogram.png and example_*.png");
    cmd->add_option("--examples", *examples, "Example images to write (worst cases first, then the first scenes)")->capture_default_str();
    cmd->add_option("--threads", *threads, "Worker threads (0: all cores)")->capture_default_str();
    add_yaw_options(cmd);
    cmd->callback([=] {
      so->classes = SplitList(*classes);
      yo->segmentation = ParseSegmentation(*segmentation);
      const auto ev = pose::EvaluateYawSynthetic(*n, *so, *yo, *threads);
      const std::string table = pose::FormatYawTable(ev.summary);
      std::cout << table << std::flush;
      if (out->empty()) return;
      EnsureDirectory(*out);
      const fs::path dir(*out);
      WriteFileAtomically(dir / "table.md", table);
      std::string csv = "index,class,true_yaw_deg,estimated_yaw_deg,error_deg,confidence,ok\n";
      for (const auto& r : ev.rows) csv += fmt::format("{},{},{:.4f},{:.4f},{:.4f},{:.4f},{}\n", r.index, r.object_class, r.true_yaw_deg, r.estimated_yaw_deg, r.error_deg, r.confidence, r.ok ? 1 : 0);
      WriteFileAtomically(dir / "rows.csv", csv);
      WriteImage(dir / "error_histogram.png", pose::RenderErrorHistogram(ev.rows));
      // Examples: the worst half first (where to look), then typical ones.
      std::vector<int> order(ev.rows.size());
      for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
      std::sort(order.begin(), order.end(), [&](int a, int b) { return ev.rows[a].error_deg > ev.rows[b].error_deg; });
      const int worst = std::min<int>(*examples / 2, static_cast<int>(order.size()));
      std::vector<int> picks(order.begin(), order.begin() + worst);
      for (int i = 0; static_cast<int>(picks.size()) < std::min<int>(*examples, static_cast<int>(ev.rows.size())); ++i) {
        if (std::find(picks.begin(), picks.end(), i) == picks.end()) picks.push_back(i);
      }
      for (std::size_t k = 0; k < picks.size(); ++k) {
        const auto scene = pose::RenderYawScene(*so, picks[k]);
        const auto r = pose::EstimateYaw(scene.image, scene.box, *yo, &scene.geometry);
        WriteImage(dir / fmt::format("example_{}_{:04d}.png", k < static_cast<std::size_t>(worst) ? "worst" : "scene", picks[k]), pose::RenderYawExample(scene, r));
      }
      spdlog::info("wrote {}/table.md, rows.csv, error_histogram.png and {} examples", *out, picks.size());
    });
  }
  {
    auto* cmd = yaw->add_subcommand("estimate", "Yaw of the object in a box of an image");
    auto image = std::make_shared<std::string>();
    auto box = std::make_shared<std::vector<double>>();
    auto camera = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    cmd->add_option("image", *image, "Image file")->required();
    cmd->add_option("--box", *box, "Detection box x y width height (px)")->required()->expected(4)->delimiter(',');
    cmd->add_option("--plane-camera", *camera, "JSON: fx fy cx cy and plane_from_camera (4x4 row-major, plane Z = 0); without it the yaw is the image angle");
    cmd->add_option("-o,--output", *out, "Visualisation PNG");
    add_yaw_options(cmd);
    cmd->callback([=] {
      yo->segmentation = ParseSegmentation(*segmentation);
      for (const double v : *box)
        if (!std::isfinite(v)) throw OptionsError(fmt::format("--box needs finite numbers, got {}", v));
      if ((*box)[2] <= 0 || (*box)[3] <= 0) throw OptionsError("--box: width and height must be > 0");
      const cv::Mat img = ReadImage(*image, 1);
      pose::PlaneCamera g;
      if (!camera->empty()) g = pose::ReadPlaneCamera(*camera);
      const auto r = pose::EstimateYaw(img, cv::Rect2d((*box)[0], (*box)[1], (*box)[2], (*box)[3]), *yo, camera->empty() ? nullptr : &g);
      nlohmann::json j = {{"ok", r.ok}, {"yaw_deg", r.yaw_deg}, {"confidence", r.confidence}, {"rectified", r.rectified}, {"aspect", r.aspect}, {"rectangularity", r.rectangularity}};
      if (!r.ok) j["failure"] = r.failure;
      std::cout << j.dump(1) << "\n";
      if (!out->empty()) WriteImage(*out, pose::RenderYawResult(r));
    });
  }
}

void RegisterTwin(CLI::App& app) {
  CLI::App* twin = GetOrAddSubcommand(app, "twin", "Digital-twin state: mobility schedule, tracking, occupancy and asset use");
  auto* cmd = twin->add_subcommand("simulate", "Replay a synthetic office (fake clock) through the twin state");
  auto so = std::make_shared<twin::OfficeSimulationOptions>();
  auto to = std::make_shared<twin::TwinOptions>();
  auto config = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto periods = std::make_shared<std::vector<double>>();
  cmd->add_option("--duration", so->duration_s, "Simulated time (s)")->capture_default_str();
  cmd->add_option("--frame-interval", so->frame_interval_s, "Seconds between frames")->capture_default_str();
  cmd->add_option("--desks", so->desks, "Desks (each with keyboard, laptop, chair)")->capture_default_str();
  cmd->add_option("--people", so->people, "People walking around")->capture_default_str();
  cmd->add_option("--seed", so->seed, "Random seed")->capture_default_str();
  cmd->add_option("--mobility", *config, "Mobility configuration JSON (periods_s, classes)");
  cmd->add_option("--periods", *periods, "Update periods movable,partially_movable,immovable (s); overrides --mobility")->expected(3)->delimiter(',');
  cmd->add_option("--use-radius", to->use_radius, "An asset is in use while a person is this close (m)")->capture_default_str();
  cmd->add_option("-o,--output", *out, "Folder for changes.jsonl, twin.json, occupancy.png");
  cmd->callback([=] {
    so->Check();  // before --desks sizes the grid
    twin::TwinOptions options = *to;
    if (!config->empty()) options.mobility = twin::LoadMobilityConfig(*config);
    if (!periods->empty()) {
      for (int i = 0; i < 3; ++i) options.mobility.period_s[i] = (*periods)[i];
    }
    options.grid_origin = Eigen::Vector2d(0, 0);
    options.grid_cell = 0.2;
    options.grid_cols = static_cast<int>(std::ceil((2.0 * ((so->desks + 1) / 2) + 1.5) / options.grid_cell));
    options.grid_rows = static_cast<int>(std::ceil(7.0 / options.grid_cell));
    twin::TwinState state(options);
    twin::JsonLinesSink sink;
    state.SetSink(&sink);
    const auto r = twin::RunOfficeSimulation(*so, state);
    std::string text = fmt::format("{} frames, {} observations, {} changes published\n\n", r.frames, r.observations, sink.count());
    text += "| mobility | period [s] | scheduled updates | added | moved | removed |\n|---|---:|---:|---:|---:|---:|\n";
    for (twin::Mobility m : {twin::Mobility::kMovable, twin::Mobility::kPartiallyMovable, twin::Mobility::kImmovable}) {
      auto get = [&](const char* kind) {
        const auto it = r.changes.find(fmt::format("{}:{}", kind, twin::MobilityName(m)));
        return it == r.changes.end() ? 0 : it->second;
      };
      text += fmt::format("| {} | {:g} | {} | {} | {} | {} |\n", twin::MobilityName(m), options.mobility.Period(m), r.scheduled_updates[static_cast<int>(m)], get("added"), get("moved"), get("removed"));
    }
    text += "\n| id | class | x [m] | y [m] | observed [s] | in use [s] | utilisation |\n|---:|---|---:|---:|---:|---:|---:|\n";
    for (const auto& o : state.objects()) {
      if (o.mobility == twin::Mobility::kMovable) continue;
      text += fmt::format("| {} | {} | {:.2f} | {:.2f} | {:.0f} | {:.0f} | {:.1f} % |\n", o.id, o.object_class, o.position.x(), o.position.y(), o.observed_s, o.in_use_s,
                          o.observed_s > 0 ? 100 * o.in_use_s / o.observed_s : 0.0);
    }
    std::cout << text << std::flush;
    if (out->empty()) return;
    EnsureDirectory(*out);
    const fs::path dir(*out);
    sink.Write(dir / "changes.jsonl");
    WriteFileAtomically(dir / "twin.json", state.ToJson() + "\n");
    WriteFileAtomically(dir / "summary.md", text);
    WriteImage(dir / "occupancy.png", twin::RenderOccupancy(state.occupancy(), 16));
    spdlog::info("wrote {}/changes.jsonl, twin.json, summary.md, occupancy.png", *out);
  });
}

void RegisterTwinRun(CLI::App& app) {
  CLI::App* twin = GetOrAddSubcommand(app, "twin", "Digital-twin state: mobility schedule, tracking, occupancy and asset use");
  auto* cmd = twin->add_subcommand("run", "Twin update loop: frames -> detect -> yaw -> floor map -> twin state (-> changes.jsonl)");
  struct Args {
    twin::TwinRunOptions run;  // the flags fill it directly
    std::vector<double> periods;
    std::string output;
  };
  auto a = std::make_shared<Args>();
  a->run.synth.camera.supersample = 1;
  a->run.synth.duration_s = 900;
  a->run.synth.frame_interval_s = 3;
  cmd->add_option("--source", a->run.source, "synth | camera | camera:N | a video file | an image folder or glob")->required();
  cmd->add_option("--detector", a->run.detector, "auto | model | truth (truth: the synthetic office's exact boxes; auto: truth for synth, else model)")
      ->check(CLI::IsMember({"auto", "model", "truth"}))->capture_default_str();
  cmd->add_option("--model", a->run.model,
                  "Model description (model.json or its folder; default: the shipped YOLOX-Nano 640), or a Darknet .cfg");
  cmd->add_option("--weights", a->run.model_weights, "Darknet .weights (with --model CFG)");
  cmd->add_option("--onnx", a->run.model_onnx, "ONNX model (with the description beside it, else a YOLO export)");
  cmd->add_option("--input-size", a->run.input_size, "Network input side (default: the model's)");
  cmd->add_option("--conf", a->run.conf,
                  "Score threshold for every class (default: the thresholds fitted for the model in the class config)");
  cmd->add_option("--detect-every", a->run.schedule.detect_every, "Detect on frames 0, N, 2N, ... and track in between (with --detect-async: offer every n-th frame)")
      ->capture_default_str();
  cmd->add_flag("--detect-async", a->run.schedule.async, "Detector on its own thread, on the latest frame; the tracker carries boxes to every frame (live sources)");
  cmd->add_option("--tracker", a->run.tracker, "lk (optical flow on points in each box) | none (frames without a detection update nothing)")
      ->capture_default_str();
  cmd->add_option("--mapping", a->run.mapping, "Image -> floor model JSON (from `vitrine mapping fit`)");
  cmd->add_option("--plane-camera", a->run.plane_camera, "Camera w.r.t. the floor (JSON as for `vitrine yaw estimate`); synth has its own");
  cmd->add_option("--class-config", a->run.class_config, "Classes of interest, mobility and periods (YAML/JSON, e.g. data/detect/office_classes.yaml)");
  cmd->add_option("--periods", a->periods, "Update periods movable,partially_movable,immovable (s)")->expected(3)->delimiter(',');
  cmd->add_option("--fps", a->run.video.fps, "Frame rate for images (and videos without timestamps)");
  cmd->add_option("--stride", a->run.video.stride, "Every n-th frame of a video / image list")->capture_default_str();
  cmd->add_option("--max-frames", a->run.video.max_frames, "Stop after this many frames (0: all)")->capture_default_str();
  cmd->add_option("--duration", a->run.synth.duration_s, "synth: simulated seconds")->capture_default_str();
  cmd->add_option("--frame-interval", a->run.synth.frame_interval_s, "synth: seconds between frames")->capture_default_str();
  cmd->add_option("--desks", a->run.synth.world.desks, "synth: desks (keyboard, laptop, chair each)")->capture_default_str();
  cmd->add_option("--people", a->run.synth.world.people, "synth: people")->capture_default_str();
  cmd->add_option("--seed", a->run.synth.world.seed, "synth: random seed")->capture_default_str();
  cmd->add_option("--width", a->run.synth.camera.width, "synth: image width")->capture_default_str();
  cmd->add_option("--height", a->run.synth.camera.height, "synth: image height")->capture_default_str();
  cmd->add_option("--supersample", a->run.synth.camera.supersample, "synth: K x K samples per pixel")->capture_default_str();
  cmd->add_option("--match-distance", a->run.twin.match_distance, "An observation continues an object of its class within this (m)")->capture_default_str();
  cmd->add_option("--annotate-every", a->run.annotate_every, "Write every n-th annotated frame to OUTPUT/frames/ (0: only the last)")->capture_default_str();
  cmd->add_option("-o,--output", a->output, "Folder for changes.jsonl, twin.json, summary.md, annotated.png, floor_plan.png, occupancy.png");
  cmd->callback([a] {
    twin::TwinRunOptions o = a->run;
    if (!a->periods.empty()) o.periods = std::array<double, 3>{a->periods[0], a->periods[1], a->periods[2]};
    o.output = a->output;
    std::cout << twin::RunTwin(o).text << std::flush;
  });
}

}  // namespace

void RegisterTwinCommands(CLI::App& app) {
  RegisterMapping(app);
  RegisterYaw(app);
  RegisterTwin(app);
  RegisterTwinRun(app);
}

}  // namespace vitrine::app
