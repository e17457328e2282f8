// `vitrine slam`: bad datasets, lists, images, depth and calibrations refused (exit 2 naming the
// file, and the line for lists) and bad options (exit 3 naming the flag), with outputs that existed
// before left as they were; a small synthetic run writing the documented files with one pose per
// input frame; frames listed but missing on disk skipped with one warning giving the count.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_test_util.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::clitest {
namespace {

using vitrine::testing::TempDir;

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The data lines of a TUM-style list or trajectory (no blank or '#' lines).
std::vector<std::string> DataLines(const fs::path& file) {
  std::istringstream in(Slurp(file));
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line[0] != '#') lines.push_back(line);
  }
  return lines;
}

std::string FileOfLine(const std::string& line) { return line.substr(line.find(' ') + 1); }

// `vitrine synth sequence` of `frames` 256x192 frames (orbit through the gallery) into `dir`.
void SynthSequence(const fs::path& dir, int frames, bool stereo = false) {
  std::vector<std::string> args = {"-q", "synth", "sequence", "-o", dir.string(), "--frames", std::to_string(frames),
                                   "--width", "256", "--height", "192", "--focal", "205"};
  if (stereo) args.push_back("--stereo");
  ExpectSuccess(RunVitrine(args, 120));
}

// A small TUM RGB-D folder written here: 64x48 textured frames, 16-bit depth (1 m), listed in
// rgb.txt / depth.txt with an RGB camera given by kIntrinsics.
constexpr const char* kIntrinsics = "60,60,31.5,23.5";
struct SmallTum {
  fs::path dir;
  std::vector<std::string> names;
  explicit SmallTum(const fs::path& d, int frames = 5) : dir(d) {
    std::string rgb = "# timestamp filename\n", depth = "# timestamp filename\n";
    cv::RNG rng(3);
    for (int i = 0; i < frames; ++i) {
      const std::string t = std::to_string(100 + i) + ".000000";
      names.push_back(t + ".png");
      cv::Mat image(48, 64, CV_8UC3);
      rng.fill(image, cv::RNG::UNIFORM, 0, 255);
      fs::create_directories(dir / "rgb");
      fs::create_directories(dir / "depth");
      cv::imwrite((dir / "rgb" / names.back()).string(), image);
      cv::imwrite((dir / "depth" / names.back()).string(), cv::Mat(48, 64, CV_16UC1, cv::Scalar(5000)));
      rgb += t + " rgb/" + names.back() + "\n";
      depth += t + " depth/" + names.back() + "\n";
    }
    WriteBytes(dir / "rgb.txt", rgb);
    WriteBytes(dir / "depth.txt", depth);
  }
  std::vector<std::string> Args(const fs::path& out) const {
    return {"slam", "--dataset", "tum", dir.string(), "--intrinsics", kIntrinsics, "-o", out.string()};
  }
};

// An output folder holding a previous run's files, which every refusal must leave as they were.
fs::path PreviousOutput(const fs::path& dir) {
  const fs::path out = dir / "out";
  WriteBytes(out / "trajectory.txt", "0 0 0 0 0 0 0 1\n");
  WriteBytes(out / "summary.json", "{\"previous\": true}\n");
  return out;
}

void ExpectRefusalLeavingDir(const fs::path& dir, const std::vector<std::string>& args, int code,
                             const std::vector<std::string>& mentions, double timeout_s = 60) {
  const DirSnapshot before(dir);
  ExpectRefusal(RunVitrine(args, timeout_s), code, mentions);
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir)), "");
}

TEST(CliSlam, BadOptionsNameTheFlag) {
  TempDir dir;
  const SmallTum tum(dir / "tum");
  const fs::path out = PreviousOutput(dir.path());
  const std::string path = tum.dir.string(), o = out.string();
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tumm", path, "-o", o}, 3, {"--dataset", "tumm"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "kitti", "--mode", "rgbd", path, "-o", o}, 3, {"--mode", "kitti"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tum", "--mode", "stereo", path, "-o", o}, 3, {"--mode"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tum", "--mode", "mono", path, "-o", o}, 3, {"--mode"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "synth", path, "-o", o, "--mesh", "--no-dense"}, 3, {"--mesh", "--no-dense"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "composite", path, "-o", o}, 3, {"--calib"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tum", path, "--intrinsics", "60,60,31.5", "-o", o}, 3, {"--intrinsics"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tum", path, "--intrinsics", kIntrinsics, "--max-frames", "-1", "-o", o},
                          3, {"--max-frames"});
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tum", path, "--intrinsics", kIntrinsics}, 3, {"--output"});
}

TEST(CliSlam, MissingFolderIsNamed) {
  TempDir dir;
  const fs::path out = PreviousOutput(dir.path());
  for (const char* dataset : {"tum", "synth", "kitti", "euroc"}) {
    SCOPED_TRACE(dataset);
    ExpectRefusalLeavingDir(out, {"slam", "--dataset", dataset, (dir / "absent").string(), "-o", out.string()}, 2, {"absent"});
  }
}

TEST(CliSlam, TimestampsOutOfOrderNameTheListAndLine) {
  TempDir dir;
  const SmallTum tum(dir / "tum");
  const fs::path out = PreviousOutput(dir.path());
  // Line 4 (the third data line) goes back in time.
  WriteBytes(tum.dir / "rgb.txt", "# timestamp filename\n100.000000 rgb/100.000000.png\n102.000000 rgb/102.000000.png\n"
                                  "101.000000 rgb/101.000000.png\n103.000000 rgb/103.000000.png\n");
  ExpectRefusalLeavingDir(out, tum.Args(out), 2, {"rgb.txt", "line 4", "out of order"});
}

TEST(CliSlam, CorruptListedImageIsNamed) {
  TempDir dir;
  const SmallTum tum(dir / "tum");
  const fs::path out = PreviousOutput(dir.path());
  WriteBytes(tum.dir / "rgb" / tum.names[2], "this is not a PNG");
  ExpectRefusalLeavingDir(out, tum.Args(out), 2, {tum.names[2]});
  // A truncated PNG too.
  const SmallTum truncated(dir / "truncated");
  const std::string bytes = Slurp(truncated.dir / "rgb" / truncated.names[3]);
  WriteBytes(truncated.dir / "rgb" / truncated.names[3], bytes.substr(0, bytes.size() / 2));
  ExpectRefusalLeavingDir(out, truncated.Args(out), 2, {truncated.names[3]});
}

TEST(CliSlam, EightBitDepthIsNamed) {
  TempDir dir;
  const SmallTum tum(dir / "tum");
  const fs::path out = PreviousOutput(dir.path());
  cv::imwrite((tum.dir / "depth" / tum.names[1]).string(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(20)));
  ExpectRefusalLeavingDir(out, tum.Args(out), 2, {"depth", tum.names[1], "wrong type"});
}

TEST(CliSlam, CalibrationThatDoesNotFitTheImagesIsNamed) {
  TempDir dir;
  const SmallTum tum(dir / "tum");
  const fs::path out = PreviousOutput(dir.path());
  // TUM with --calib for 320x240 views (the images are 64x48).
  const fs::path wrong = dir / "wrong_calib.yaml";
  SaveStereoCalibration(wrong, StereoCalibration::Ideal({320, 240}, 300, 159.5, 119.5, 0.1));
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "tum", tum.dir.string(), "--calib", wrong.string(), "-o", out.string()},
                          2, {"wrong_calib.yaml", "320x240"});
  // A side-by-side composite video of 2 x 160x120 views with the same calibration.
  const fs::path video = dir / "rig.avi";
  cv::VideoWriter writer(video.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, {320, 120});
  if (!writer.isOpened()) GTEST_SKIP() << "OpenCV has no MJPG/AVI writer here";
  cv::Mat frame(120, 320, CV_8UC3);
  cv::RNG rng(5);
  for (int i = 0; i < 3; ++i) {
    rng.fill(frame, cv::RNG::UNIFORM, 0, 255);
    writer.write(frame);
  }
  writer.release();
  ExpectRefusalLeavingDir(out, {"slam", "--dataset", "composite", video.string(), "--calib", wrong.string(), "-o", out.string()},
                          2, {"wrong_calib.yaml"});
}

TEST(CliSlam, SmallSyntheticRunWritesTheDocumentedFiles) {
  TempDir dir;
  const fs::path seq = dir / "seq";
  SynthSequence(seq, 24);
  const fs::path out = dir / "out";
  const RunResult r = RunVitrine({"-q", "slam", "--dataset", "synth", seq.string(), "--max-frames", "20", "--deterministic",
                                  "--mesh", "--mesh-voxel", "0.02", "--kitti", "-o", out.string()},
                                 120);
  ExpectSuccess(r);
  EXPECT_NE(r.out.find("ATE"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("frames            20"), std::string::npos) << r.out;
  for (const char* name : {"trajectory.txt", "trajectory_kitti.txt", "keyframes.txt", "map.vslam", "dense_map.ply",
                           "dense_map.glb", "mesh.ply", "mesh.glb", "trajectory.png", "summary.json"}) {
    EXPECT_TRUE(fs::is_regular_file(out / name)) << name;
  }
  // One pose per input frame, with the input's timestamps.
  const std::vector<std::string> rgb = DataLines(seq / "rgb.txt");
  const std::vector<std::string> trajectory = DataLines(out / "trajectory.txt");
  ASSERT_EQ(trajectory.size(), 20u);
  for (std::size_t i = 0; i < trajectory.size(); ++i) {
    EXPECT_EQ(trajectory[i].substr(0, trajectory[i].find(' ')), rgb[i].substr(0, rgb[i].find(' '))) << "frame " << i;
  }
  const std::vector<std::string> kitti = DataLines(out / "trajectory_kitti.txt");
  ASSERT_EQ(kitti.size(), 20u);
  std::istringstream first(kitti[0]);
  std::vector<double> m;
  for (double v; first >> v;) m.push_back(v);
  ASSERT_EQ(m.size(), 12u);
  const std::vector<double> identity = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
  for (std::size_t i = 0; i < 12; ++i) EXPECT_NEAR(m[i], identity[i], 1e-9) << "first KITTI pose, value " << i;
  const nlohmann::json summary = nlohmann::json::parse(Slurp(out / "summary.json"));
  EXPECT_EQ(summary["frames"].get<int>(), 20);
  EXPECT_GE(summary["tracked"].get<int>(), 19);
  EXPECT_LT(summary["ate_rmse_m"].get<double>(), 0.02);
  EXPECT_GT(summary["dense_points"].get<int>(), 1000);
  EXPECT_GT(summary["mesh_triangles"].get<int>(), 1000);
  const cv::Mat plot = cv::imread((out / "trajectory.png").string());
  EXPECT_GT(plot.cols, 100);

  // Without --kitti and --mesh those files are not written; --no-dense writes no dense map.
  const fs::path plain = dir / "plain";
  ExpectSuccess(RunVitrine({"-q", "slam", "--dataset", "synth", seq.string(), "--max-frames", "8", "--no-dense", "-o",
                            plain.string()},
                           120));
  EXPECT_EQ(DataLines(plain / "trajectory.txt").size(), 8u);
  for (const char* name : {"trajectory_kitti.txt", "mesh.ply", "dense_map.ply", "dense_map.glb"}) {
    EXPECT_FALSE(fs::exists(plain / name)) << name;
  }
}

TEST(CliSlam, ListedButMissingFramesWarnOnceWithTheCount) {
  TempDir dir;
  const fs::path seq = dir / "seq";
  SynthSequence(seq, 20);
  const std::vector<std::string> rgb = DataLines(seq / "rgb.txt");
  ASSERT_EQ(rgb.size(), 20u);
  fs::remove(seq / FileOfLine(rgb[7]));
  fs::remove(seq / FileOfLine(rgb[12]));
  const fs::path out = dir / "out";
  const RunResult r = RunVitrine({"-q", "slam", "--dataset", "synth", seq.string(), "--no-dense", "-o", out.string()}, 120);
  ExpectSuccess(r);
  std::size_t warnings = 0;
  for (std::size_t at = r.err.find("not on disk"); at != std::string::npos; at = r.err.find("not on disk", at + 1)) ++warnings;
  EXPECT_EQ(warnings, 1u) << r.err;
  EXPECT_NE(r.err.find("2 of 20"), std::string::npos) << r.err;
  // The 18 frames read each get a pose; the two absent ones are not input frames.
  const std::vector<std::string> trajectory = DataLines(out / "trajectory.txt");
  ASSERT_EQ(trajectory.size(), 18u);
  for (const std::string& line : trajectory) {
    const std::string t = line.substr(0, line.find(' '));
    EXPECT_NE(t, rgb[7].substr(0, rgb[7].find(' ')));
    EXPECT_NE(t, rgb[12].substr(0, rgb[12].find(' ')));
  }
}

}  // namespace
}  // namespace vitrine::clitest
