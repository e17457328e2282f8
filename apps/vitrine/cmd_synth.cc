// `vitrine synth stereo|sequence`: synthetic scenes with exact ground truth.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <chrono>

#include "commands.h"
#include "vitrine/core/error.h"
#include "vitrine/synth/render.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/synth/synth_io.h"

namespace vitrine::app {
namespace {

struct CommonArgs {
  std::string scene = "gallery";
  std::string texture = "rich";
  std::uint64_t seed = 1;
  int supersample = 1;
  int threads = 0;
  double noise = 0;
};

void AddCommon(CLI::App* cmd, CommonArgs& a) {
  cmd->add_option("--scene", a.scene, "Scene layout: room, gallery or office")->capture_default_str();
  cmd->add_option("--texture", a.texture, "Texture: rich or poor (low texture)")->capture_default_str();
  cmd->add_option("--seed", a.seed, "Random seed (same seed -> identical files)")->capture_default_str();
  cmd->add_option("--supersample", a.supersample, "K x K colour samples per pixel (anti-aliasing); GT is from the pixel centre")
      ->capture_default_str();
  cmd->add_option("--noise", a.noise, "Gaussian sensor noise sigma in 8-bit units (seeded)")->capture_default_str();
  cmd->add_option("--threads", a.threads, "Worker threads (0 = all cores; output does not depend on it)")->capture_default_str();
}

synth::Scene BuildScene(const CommonArgs& a) {
  synth::SceneOptions so;
  so.kind = synth::ParseSceneKind(a.scene);
  so.texture = synth::ParseTextureMode(a.texture);
  so.seed = a.seed;
  return synth::MakeScene(so);
}

synth::RenderOptions BuildRender(const CommonArgs& a) {
  synth::RenderOptions ro;
  ro.supersample = a.supersample;
  ro.threads = a.threads;
  ro.noise_sigma = a.noise;
  ro.noise_seed = a.seed;
  return ro;
}

}  // namespace

void RegisterSynthCommand(CLI::App& app) {
  CLI::App* synth = GetOrAddSubcommand(app, "synth", "Synthetic indoor scenes with exact ground truth (stereo pairs, RGB-D sequences)");

  // --- synth stereo ---
  auto stereo_args = std::make_shared<CommonArgs>();
  auto rig = std::make_shared<synth::StereoRigSpec>();
  auto out_dir = std::make_shared<std::string>();
  auto lighting = std::make_shared<double>(0.0);
  CLI::App* stereo = synth->add_subcommand("stereo", "Render a rectified stereo pair with GT disparity, occlusion mask and depth");
  stereo->add_option("-o,--output", *out_dir, "Output folder (layout of ../shared/data/stereo/<scene>/)")->required();
  stereo->add_option("--width", rig->width, "Image width")->capture_default_str();
  stereo->add_option("--height", rig->height, "Image height")->capture_default_str();
  stereo->add_option("--focal", rig->focal, "Focal length in pixels (0 = max(0.58 width, 1.1 height))")->capture_default_str();
  stereo->add_option("--baseline", rig->baseline, "Baseline in metres (ignored with --max-disp)")->capture_default_str();
  stereo->add_option("--max-disp", rig->max_disp, "Choose the baseline so GT disparities fill [~5, N) (N = search range)")
      ->capture_default_str();
  stereo->add_option("--lighting-change", *lighting,
                     "Right camera exposure differs by this fraction (0.3: right is 30 % brighter; < 0 darker)")
      ->capture_default_str();
  AddCommon(stereo, *stereo_args);
  stereo->callback([=] {
    if (*lighting <= -1.0) throw OptionsError("synth stereo: --lighting-change must be > -1");
    const auto start = std::chrono::steady_clock::now();
    const synth::Scene scene = BuildScene(*stereo_args);
    synth::StereoRigSpec spec = *rig;
    spec.right_gain = 1.0 + *lighting;
    const synth::StereoScene s = synth::RenderStereoPair(scene, spec, BuildRender(*stereo_args));
    synth::StereoFolderInfo info;
    info.scene = stereo_args->scene;
    info.texture = stereo_args->texture;
    info.seed = stereo_args->seed;
    info.supersample = stereo_args->supersample;
    info.lighting_change = *lighting;
    const synth::StereoFolderStats st = synth::WriteStereoSceneFolder(*out_dir, s, info);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    spdlog::info("synth stereo: {} {}x{}, f {:.1f} px, baseline {:.4f} m, GT disparity {:.2f}..{:.2f} px (max_disp {}), "
                 "non-occluded {:.1f} %, {:.2f} s",
                 stereo_args->scene, spec.width, spec.height, s.camera.fx, s.baseline, st.gt_min_px, st.gt_max_px, s.max_disp,
                 st.nonocc_pct, seconds);
    fmt::print("Wrote {}/ (left.png right.png gt.pfm gt_right.pfm nonocc.png depth.png calib.yaml gt_preview.png meta.json)\n",
               *out_dir);
  });

  // --- synth sequence ---
  auto seq_args = std::make_shared<CommonArgs>();
  auto seq = std::make_shared<synth::SequenceOptions>();
  auto seq_dir = std::make_shared<std::string>();
  auto trajectory = std::make_shared<std::string>("orbit");
  CLI::App* sequence = synth->add_subcommand(
      "sequence", "Render a camera sequence (TUM RGB-D layout) with exact poses, depth, optional right images and a walking person");
  sequence->add_option("-o,--output", *seq_dir, "Output folder")->required();
  sequence->add_option("--frames", seq->frames, "Number of frames")->capture_default_str();
  sequence->add_option("--fps", seq->fps, "Frame rate (timestamps)")->capture_default_str();
  sequence->add_option("--trajectory", *trajectory, "orbit, walk or handheld (slow walk with hand jitter)")->capture_default_str();
  sequence->add_flag("--person", seq->person, "Add a walking person and write its masks (mask/)");
  sequence->add_flag("--stereo", seq->stereo, "Also write right images (right/) and calib.yaml");
  sequence->add_option("--width", seq->width, "Image width")->capture_default_str();
  sequence->add_option("--height", seq->height, "Image height")->capture_default_str();
  sequence->add_option("--focal", seq->focal, "Focal length in pixels")->capture_default_str();
  sequence->add_option("--baseline", seq->baseline, "Stereo baseline in metres")->capture_default_str();
  sequence->add_option("--lighting-change", seq->lighting_change, "Light intensity varies by +-this fraction over the sequence")
      ->capture_default_str();
  AddCommon(sequence, *seq_args);
  sequence->callback([=] {
    const auto start = std::chrono::steady_clock::now();
    synth::SequenceOptions options = *seq;
    options.trajectory = synth::ParseTrajectoryKind(*trajectory);
    options.render = BuildRender(*seq_args);
    options.seed = seq_args->seed;
    const synth::Scene scene = BuildScene(*seq_args);
    const synth::SequenceSummary summary = synth::WriteSequence(*seq_dir, scene, options);
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    spdlog::info("synth sequence: {} frames of {} ({}), path {:.2f} m, person visible in {} frames, {:.1f} s", summary.frames,
                 seq_args->scene, *trajectory, summary.path_length_m, summary.person_frames, seconds);
    fmt::print("Wrote {}/ (rgb/ depth/{}{} rgb.txt depth.txt associations.txt groundtruth.txt camera.json meta.json)\n",
               *seq_dir, options.stereo ? " right/ calib.yaml" : "", options.person ? " mask/" : "");
  });
}

}  // namespace vitrine::app
