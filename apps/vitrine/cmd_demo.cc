// `vitrine demo`: the main job on built-in sample data, end to end:
// synthesise a textured gallery with exact ground truth -> S-ELAS (and OpenCV SGBM
// for comparison) -> accuracy against the ground truth -> coloured point cloud.
// Nothing outside the repository is needed.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <chrono>
#include <cstdio>
#include <limits>
#include <memory>

#include "commands.h"
#include "vitrine/cloud/backproject.h"
#include "vitrine/cloud/filters.h"
#include "vitrine/cloud/gltf_io.h"
#include "vitrine/cloud/ply_io.h"
#include "vitrine/core/colormap.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/progress.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/eval/stereo_metrics.h"
#include "vitrine/stereo/opencv_matchers.h"
#include "vitrine/stereo/s_elas.h"
#include "vitrine/cloud/texture_atlas.h"
#include "vitrine/cloud/tsdf.h"
#include "vitrine/cloud/voxel_map.h"
#include "vitrine/slam/slam_run.h"
#include "vitrine/survey/analysis.h"
#include "vitrine/survey/charts.h"
#include "vitrine/survey/questionnaire.h"
#include "vitrine/survey/report.h"
#include "vitrine/survey/simulate.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/synth/synth_io.h"

namespace vitrine::app {
namespace {

struct DemoArgs {
  std::string output = "out/demo";
  int width = 640, height = 480, max_disp = 64;
  std::uint64_t seed = 1;
  int threads = 0;
  int frames = 24;
  int slam_frames = 120;
};

double Ms(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - since).count();
}

void RunDemo(const DemoArgs& args) {
  const fs::path out(args.output);
  EnsureDirectory(out);
  Progress progress("demo", 7);

  // 1. Synthetic gallery with exact ground truth (same layout as the shared Middlebury scenes).
  auto t0 = std::chrono::steady_clock::now();
  synth::SceneOptions scene_options;
  scene_options.seed = args.seed;
  const synth::Scene scene = synth::MakeScene(scene_options);
  synth::StereoRigSpec rig;
  rig.width = args.width;
  rig.height = args.height;
  rig.max_disp = args.max_disp;
  synth::RenderOptions render;
  render.supersample = 2;
  render.threads = args.threads;
  const synth::StereoScene pair = synth::RenderStereoPair(scene, rig, render);
  synth::StereoFolderInfo info;
  info.scene = "demo_gallery";
  info.seed = args.seed;
  info.supersample = render.supersample;
  synth::WriteStereoSceneFolder(out / "scene", pair, info);
  spdlog::info("rendered {}x{} stereo pair in {:.0f} ms -> {}", args.width, args.height, Ms(t0), (out / "scene").string());
  progress.Advance();

  // 2. Stereo matching: S-ELAS (dense preset) and OpenCV SGBM on the same pair.
  t0 = std::chrono::steady_clock::now();
  stereo::SElasOptions elas = stereo::SElasPreset("dense");
  elas.disp_max = pair.max_disp - 1;
  elas.threads = args.threads;
  const stereo::SElasResult ours = stereo::ComputeSElas(pair.left, pair.right, elas);
  const double elas_ms = Ms(t0);
  for (const auto& w : ours.warnings) spdlog::warn("S-ELAS: {}", w);
  t0 = std::chrono::steady_clock::now();
  stereo::SgbmOptions sgbm;
  sgbm.mode = stereo::SgbmOptions::Mode::kThreeWay;
  sgbm.max_disp = pair.max_disp;
  const cv::Mat sgbm_disp = stereo::ComputeSgbmDisparity(pair.left, pair.right, sgbm);
  const double sgbm_ms = Ms(t0);
  progress.Advance();

  // 3. Accuracy against the exact ground truth (non-occluded pixels).
  const cv::Mat mask = pair.nonocc;
  const auto m_ours = eval::ComputeStereoMetrics(ours.left, pair.disparity_left, mask);
  const auto m_sgbm = eval::ComputeStereoMetrics(sgbm_disp, pair.disparity_left, mask);
  ColormapOptions cm;
  cm.min_value = 0;
  cm.max_value = pair.max_disp;
  WriteDisparity(out / "disparity_s-elas.pfm", ours.left);
  WriteImage(out / "disparity_s-elas.png", ColorizeScalarField(ours.left, cm));
  WriteImage(out / "disparity_sgbm3way.png", ColorizeScalarField(sgbm_disp, cm));
  WriteImage(out / "disparity_gt.png", ColorizeScalarField(pair.disparity_left, cm));
  progress.Advance();

  // 4. Coloured point cloud from the S-ELAS disparity (z = f b / d), voxel-filtered.
  const cloud::PointCloud raw = cloud::DisparityToCloud(ours.left, pair.left, pair.Calibration().Q);
  cloud::VoxelDownsampleOptions voxel;
  voxel.voxel_size = 0.01;
  const cloud::PointCloud points = cloud::VoxelDownsample(raw, voxel);
  cloud::WritePly(out / "cloud.ply", points, /*binary=*/true);
  cloud::WriteGlb(out / "cloud.glb", points);
  progress.Advance();

  // 5. A camera walking through the room while a person walks by: depth frames with exact
  //    poses fused into a TSDF; the person's pixels are masked out so they never enter the model.
  synth::SequenceOptions seq;
  seq.frames = args.frames;
  seq.trajectory = synth::TrajectoryKind::kOrbit;
  seq.person = true;
  seq.width = 320;
  seq.height = 240;
  seq.focal = 262.5;
  seq.fps = 4;
  seq.seed = args.seed;
  seq.render.threads = args.threads;
  const Trajectory trajectory = synth::MakeTrajectory(scene, seq);
  const PinholeCamera seq_camera = synth::SequenceCamera(seq);
  cloud::TsdfOptions tsdf_options;
  tsdf_options.voxel_size = 0.02;
  tsdf_options.truncation = 0.08;
  cloud::TsdfVolume tsdf(tsdf_options);
  // The same frames into the bounded local (1 cm) / global (5 cm) maps, the person NOT
  // masked: the free-space test must remove them where later frames see the room behind.
  cloud::LocalGlobalMapOptions map_options;
  map_options.local.voxel_size = 0.02;  // the demo frames are 320x240
  map_options.max_depth = 8.0;
  cloud::LocalGlobalMap maps(map_options);
  t0 = std::chrono::steady_clock::now();
  std::vector<cloud::TextureView> texture_views;  // every 6th frame textures the mesh
  for (int i = 0; i < static_cast<int>(trajectory.size()); ++i) {
    const synth::SequenceFrame frame = synth::RenderSequenceFrame(scene, seq, trajectory[i], i);
    cv::Mat keep;
    if (!frame.mask.empty()) keep = frame.mask == 0;
    tsdf.Integrate(frame.depth, frame.rgb, seq_camera, frame.world_from_camera, keep);
    maps.AddFrame(frame.depth, frame.rgb, seq_camera, frame.world_from_camera);
    if (i % 6 == 0) texture_views.push_back({frame.rgb, frame.depth, keep, seq_camera, frame.world_from_camera});
  }
  cloud::TriangleMesh mesh = tsdf.ExtractMesh();
  cloud::WriteGlb(out / "room_mesh.glb", mesh);
  cloud::WritePly(out / "room_mesh.ply", mesh, /*binary=*/true);
  const cloud::TexturedMesh textured = cloud::BuildTextureAtlas(mesh, texture_views);
  cloud::WriteGlb(out / "room_textured.glb", textured);
  WriteTumTrajectory(out / "room_trajectory.txt", trajectory);
  cloud::WritePly(out / "room_local_map.ply", maps.local().ToPointCloud(), /*binary=*/true);
  cloud::WritePly(out / "room_global_map.ply", maps.global().ToPointCloud(), /*binary=*/true);
  const cloud::MapStats map_stats = maps.stats();
  const double fuse_ms = Ms(t0);
  progress.Advance();

  // 6. Visitor study: the 11-item MOS questionnaire of a virtual-museum visit (simulated answers).
  const survey::Questionnaire questionnaire = survey::SampleQuestionnaire();
  survey::SimulationOptions sim;
  sim.seed = args.seed;
  const survey::SurveyReport survey_report = survey::AnalyzeSurvey(survey::SimulateResponses(questionnaire, sim), questionnaire);
  survey::WriteReportFiles(survey_report, out / "survey");
  survey::WriteDistributionCharts(survey_report, out / "survey");
  progress.Advance();

  // 7. SLAM: a hand-held RGB-D walk through the gallery, tracked without its poses; the dense
  //    map and mesh come from SLAM's keyframes; ATE against the renderer's exact poses.
  t0 = std::chrono::steady_clock::now();
  synth::SequenceOptions walk;
  walk.frames = args.slam_frames;
  walk.trajectory = synth::TrajectoryKind::kHandheld;
  walk.width = 320;
  walk.height = 240;
  walk.focal = 262.5;
  walk.seed = args.seed;
  walk.render.threads = args.threads;
  // Rendered frame by frame as SLAM asks for them (nothing read back from disk).
  const Trajectory walk_truth = synth::MakeTrajectory(scene, walk);
  slam::SequenceInfo walk_info;
  walk_info.kind = slam::DatasetKind::kSynth;
  walk_info.mode = slam::SensorMode::kRgbd;
  walk_info.camera = synth::SequenceCamera(walk);
  walk_info.ground_truth = walk_truth;
  walk_info.frame_count = static_cast<int>(walk_truth.size());
  walk_info.description = fmt::format("rendered hand-held walk, {} frames, {}x{}", walk_truth.size(), walk.width, walk.height);
  int walk_next = 0;
  auto walk_sequence = slam::MakeSequence(walk_info, [&]() -> std::optional<slam::InputFrame> {
    if (walk_next >= static_cast<int>(walk_truth.size())) return std::nullopt;
    const int i = walk_next++;
    synth::SequenceFrame rendered = synth::RenderSequenceFrame(scene, walk, walk_truth[i], i);
    slam::InputFrame frame;
    frame.index = i;
    frame.timestamp = walk_truth[i].timestamp;
    frame.name = fmt::format("frame {}", i);
    frame.image = rendered.rgb;
    cv::Mat depth = rendered.depth.clone();
    depth.setTo(0, depth != depth);                          // NaN -> none
    depth.setTo(0, depth == std::numeric_limits<float>::infinity());
    frame.depth = depth;
    return frame;
  });
  slam::SlamRunOptions slam_options;
  slam_options.slam.deterministic = true;
  slam_options.output = out / "slam";
  slam_options.mesh = true;
  slam_options.mesh_voxel = 0.02;
  slam_options.progress = false;
  const slam::SlamRunResult slam_result = slam::RunSlam(slam_options, std::move(walk_sequence));
  const double slam_ms = Ms(t0);
  progress.Advance();
  progress.Finish();

  std::printf("\nVitrine demo: synthetic gallery %dx%d, disparities [0, %d)\n\n", args.width, args.height, pair.max_disp);
  std::printf("%-12s %9s %9s %9s %9s %10s %9s\n", "method", "bad-1 %", "bad-2 %", "bad-3 %", "avgerr", "density %", "time ms");
  for (const auto& [name, m, ms] : {std::tuple{"S-ELAS", m_ours, elas_ms}, std::tuple{"SGBM-3WAY", m_sgbm, sgbm_ms}}) {
    std::printf("%-12s %9.2f %9.2f %9.2f %9.3f %10.1f %9.0f\n", name, m.Bad(1.0), m.Bad(2.0), m.Bad(3.0), m.avg_err_px,
                m.density_pct, ms);
  }
  std::printf("\nTSDF fusion of %zu rendered frames (2 cm voxels, person masked out): %zu triangles, %.0f ms\n",
              trajectory.size(), mesh.triangles.size(), fuse_ms);
  std::printf("\nSLAM of a %d-frame hand-held RGB-D walk (320x240, poses not used), %.0f ms with rendering:\n%s",
              args.slam_frames, slam_ms, slam::FormatSlamSummary(slam_result).c_str());
  std::printf("\n%s", survey::FormatReportTable(survey_report).c_str());
  std::printf("\noutputs in %s:\n", out.string().c_str());
  std::printf("  scene/                 left.png right.png gt.pfm nonocc.png calib.yaml meta.json (exact ground truth)\n");
  std::printf("  disparity_s-elas.pfm   S-ELAS disparity (float px, inf = none); previews: disparity_{s-elas,sgbm3way,gt}.png\n");
  std::printf("  cloud.ply / cloud.glb  coloured point cloud, %zu points after a 1 cm voxel filter (%zu raw)\n",
              points.size(), raw.size());
  std::printf("  room_mesh.glb / .ply   TSDF mesh with vertex colours (open the .glb in three.js or Blender); room_trajectory.txt (TUM)\n");
  std::printf("  room_{local,global}_map.ply  bounded maps of the same frames, person not masked: %zu local (2 cm) and %zu "
              "global (5 cm) voxels, %.1f MiB, %zu voxels removed as seen through\n",
              map_stats.local_voxels, map_stats.global_voxels, map_stats.memory_bytes / 1048576.0, map_stats.removed_free);
  std::printf("  room_textured.glb      the same mesh textured from %zu of the frames (atlas %dx%d, %.0f %% of the surface)\n",
              texture_views.size(), textured.atlas.cols, textured.atlas.rows, 100 * textured.stats.textured_fraction);
  std::printf("  survey/                MOS / Cronbach's alpha tables (csv, json) and distribution charts (svg, png)\n");
  std::printf("  slam/                  trajectory.txt keyframes.txt dense_map.ply/.glb mesh.ply/.glb trajectory.png summary.json\n");
}

}  // namespace

void RegisterDemoCommand(CLI::App& app) {
  auto args = std::make_shared<DemoArgs>();
  CLI::App* cmd = app.add_subcommand("demo", "Run the main job on built-in synthetic data (no external data needed)");
  cmd->add_option("-o,--output", args->output, "Output folder")->capture_default_str();
  cmd->add_option("--width", args->width, "Image width")->capture_default_str();
  cmd->add_option("--slam-frames", args->slam_frames, "Frames of the SLAM walk")->capture_default_str();
  cmd->add_option("--height", args->height, "Image height")->capture_default_str();
  cmd->add_option("--max-disp", args->max_disp, "Disparity search range")->capture_default_str();
  cmd->add_option("--seed", args->seed, "Scene seed")->capture_default_str();
  cmd->add_option("--threads", args->threads, "Worker threads (0 = all cores)");
  cmd->add_option("--frames", args->frames, "Frames of the walk-through fused into the room mesh")->capture_default_str();
  cmd->callback([args] { RunDemo(*args); });
}

}  // namespace vitrine::app
