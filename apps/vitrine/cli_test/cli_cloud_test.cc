// The cloud commands (`reconstruct`, `filter`, `mesh`, `measure`, `render`) on degenerate clouds,
// resource-exploding and out-of-range options, inconsistent headers and mismatched calibrations:
// each is a clean refusal (exit 2 naming the file, or 3 naming the flag), never a crash, a hang, an
// out-of-memory kill or an exit 1, and a pre-existing output is left as it was.
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "cli_test_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::clitest {
namespace {

using vitrine::testing::TempDir;

// An ASCII PLY of the points (x y z per row).
std::string PlyOf(const std::vector<std::array<double, 3>>& points) {
  std::string s = "ply\nformat ascii 1.0\nelement vertex " + std::to_string(points.size()) +
                  "\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  char line[128];
  for (const auto& p : points) {
    std::snprintf(line, sizeof line, "%.9g %.9g %.9g\n", p[0], p[1], p[2]);
    s += line;
  }
  return s;
}

// n points on a sphere of radius r around (c, c, c).
std::vector<std::array<double, 3>> Sphere(int n, double r, double c = 0) {
  std::vector<std::array<double, 3>> pts;
  const double golden = M_PI * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, rr = std::sqrt(1 - z * z), a = golden * i;
    pts.push_back({c + r * rr * std::cos(a), c + r * rr * std::sin(a), c + r * z});
  }
  return pts;
}

// A folder of `frames` TUM depth PNGs (w x h, a wall at 1 m).
void WriteDepthFrames(const fs::path& dir, int frames, int w, int h) {
  fs::create_directories(dir);
  for (int i = 0; i < frames; ++i) {
    cv::Mat d(h, w, CV_16U, cv::Scalar(5000));
    cv::imwrite((dir / (std::to_string(i) + ".png")).string(), d);
  }
}

// Runs `args` and expects the refusal, with `dir`'s files (the pre-existing outputs) unchanged.
void ExpectRefusalLeavingDir(const fs::path& dir, const std::vector<std::string>& args, int code,
                             const std::vector<std::string>& mentions, double timeout_s = 60) {
  const DirSnapshot before(dir);
  ExpectRefusal(RunVitrine(args, timeout_s), code, mentions);
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir)), "");
}

TEST(CliCloud, MeshRefusesDegenerateCloudsNamingTheFile) {
  TempDir dir;
  WriteBytes(dir / "out" / "m.ply", "previous mesh");
  const std::string out = (dir / "out" / "m.ply").string();
  // All points identical; spread to ~1e38; two positions only (a line); huge coordinates in a PCD.
  WriteBytes(dir / "same.ply", PlyOf(std::vector<std::array<double, 3>>(200, {1, 2, 3})));
  std::vector<std::array<double, 3>> spread = Sphere(300, 1e38);
  WriteBytes(dir / "spread.ply", PlyOf(spread));
  std::vector<std::array<double, 3>> two(100, {0, 0, 0});
  for (int i = 0; i < 50; ++i) two[i] = {1, 1, 1};
  WriteBytes(dir / "two.ply", PlyOf(two));
  std::string pcd = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n";
  for (int i = 0; i < 3; ++i) pcd += "3e38 3e38 3e38\n";
  WriteBytes(dir / "huge.pcd", pcd);
  WriteBytes(dir / "empty.ply", PlyOf({}));
  WriteBytes(dir / "one.ply", PlyOf({{1, 2, 3}}));
  for (const char* name : {"same.ply", "two.ply", "huge.pcd", "empty.ply", "one.ply"}) {
    ExpectRefusalLeavingDir(dir / "out", {"mesh", (dir / name).string(), "-o", out}, 2, {name});
  }
  // A sphere at 1e38 scale is a well-posed surface: Poisson runs in the cloud's unit frame.
  // (Its mesh may reach past float range once scaled back: then that is the refusal.)
  const RunResult r = RunVitrine({"mesh", (dir / "spread.ply").string(), "-o", (dir / "spread_mesh.ply").string(), "--depth", "5"});
  EXPECT_EQ(r.signal, 0) << r.err;
  EXPECT_FALSE(r.timed_out);
  EXPECT_TRUE(r.exit_code == 0 || r.exit_code == 2) << r.command << "\n" << r.err;
  if (r.exit_code == 2) EXPECT_NE(r.err.find("spread.ply"), std::string::npos) << r.err;
}

TEST(CliCloud, PoissonDepthRangeIsWhatOpen3DAccepts) {
  TempDir dir;
  WriteBytes(dir / "s.ply", PlyOf(Sphere(400, 1)));
  WriteBytes(dir / "out" / "m.ply", "previous mesh");
  const std::string in = (dir / "s.ply").string(), out = (dir / "out" / "m.ply").string();
  ExpectRefusalLeavingDir(dir / "out", {"mesh", in, "-o", out, "--depth", "1"}, 3, {"--depth"});
  ExpectRefusalLeavingDir(dir / "out", {"mesh", in, "-o", out, "--depth", "17"}, 3, {"--depth"});
  ExpectRefusalLeavingDir(dir / "out", {"mesh", in, "-o", out, "--trim", "1.5"}, 3, {"--trim"});
  ExpectRefusalLeavingDir(dir / "out", {"mesh", in, "-o", out, "--normals-radius", "nan"}, 3, {"--normals-radius"});
  ExpectRefusalLeavingDir(dir / "out", {"mesh", in, "-o", out, "--sensor", "0,nan,0"}, 3, {"--sensor"});
  ExpectSuccess(RunVitrine({"mesh", in, "-o", (dir / "d2.ply").string(), "--depth", "2", "--trim", "0"}));
  // reconstruct: the same check, before anything is written.
  WriteDepthFrames(dir / "depth", 1, 32, 24);
  WriteBytes(dir / "out" / "cloud.ply", "previous cloud");
  ExpectRefusalLeavingDir(dir / "out",
                          {"reconstruct", "--depth", (dir / "depth").string(), "--intrinsics", "30,30,16,12", "-o",
                           (dir / "out" / "cloud.ply").string(), "--mesh", out, "--mesh-method", "poisson",
                           "--poisson-depth", "1"},
                          3, {"--poisson-depth"});
}

TEST(CliCloud, FilterNormalsOnHugeCoordinatesDoesNotCorruptTheHeap) {
  TempDir dir;
  std::vector<std::array<double, 3>> plane;
  for (int i = 0; i < 40; ++i) {
    for (int j = 0; j < 40; ++j) plane.push_back({1e20 + i * 1e18, 1e20 + j * 1e18, 3e20});
  }
  plane.push_back({1.5e20, 1.5e20, 3e20});  // 1601 points: padding in the AVX2 kernels' last vector
  WriteBytes(dir / "huge.ply", PlyOf(plane));
  const std::string in = (dir / "huge.ply").string();
  ExpectSuccess(RunVitrine({"filter", in, "-o", (dir / "n.ply").string(), "--normals", "1e21"}));
  // A radius far too small for that extent is the file's problem, named with the flag.
  WriteBytes(dir / "out" / "n.ply", "previous cloud");
  for (const char* flag : {"--normals", "--radius", "--voxel"}) {
    ExpectRefusalLeavingDir(dir / "out", {"filter", in, "-o", (dir / "out" / "n.ply").string(), flag, "0.05"}, 2,
                            {"huge.ply", flag});
  }
}

TEST(CliCloud, BadNumericOptionsNameTheFlag) {
  TempDir dir;
  WriteBytes(dir / "s.ply", PlyOf(Sphere(200, 1)));
  WriteBytes(dir / "out" / "f.ply", "previous cloud");
  const std::string in = (dir / "s.ply").string(), out = (dir / "out" / "f.ply").string();
  for (const char* flag : {"--voxel", "--radius", "--normals"}) {
    for (const char* value : {"-1", "nan", "inf"}) {
      ExpectRefusalLeavingDir(dir / "out", {"filter", in, "-o", out, flag, value}, 3, {flag});
    }
  }
  ExpectRefusalLeavingDir(dir / "out", {"filter", in, "-o", out, "--normals", "0.5", "--max-nn", "2"}, 3, {"--max-nn"});
  ExpectRefusalLeavingDir(dir / "out", {"filter", in, "-o", out, "--radius", "0.5", "--min-neighbours", "-1"}, 3,
                          {"--min-neighbours"});
  // render
  WriteBytes(dir / "out" / "r.png", "previous picture");
  const std::string png = (dir / "out" / "r.png").string();
  ExpectRefusalLeavingDir(dir / "out", {"render", in, "-o", png, "--azimuth", "nan"}, 3, {"--azimuth"});
  ExpectRefusalLeavingDir(dir / "out", {"render", in, "-o", png, "--elevation", "inf"}, 3, {"--elevation"});
  ExpectRefusalLeavingDir(dir / "out", {"render", in, "-o", png, "--point-radius", "-1"}, 3, {"--point-radius"});
  // reconstruct
  WriteDepthFrames(dir / "depth", 1, 32, 24);
  WriteBytes(dir / "out" / "c.ply", "previous cloud");
  const std::vector<std::string> base = {"reconstruct", "--depth", (dir / "depth").string(), "--intrinsics", "30,30,16,12",
                                         "-o", (dir / "out" / "c.ply").string()};
  for (const auto& [flag, value] : std::vector<std::pair<std::string, std::string>>{
           {"--depth-scale", "-1"}, {"--depth-scale", "nan"}, {"--voxel", "-1"}, {"--voxel", "nan"}, {"--normals", "-1"},
           {"--normals", "nan"}, {"--max-depth", "nan"}, {"--min-depth", "-1"}}) {
    std::vector<std::string> args = base;
    args.push_back(flag);
    args.push_back(value);
    ExpectRefusalLeavingDir(dir / "out", args, 3, {flag});
  }
  std::vector<std::string> args = base;
  args[4] = "30,nan,16,12";
  ExpectRefusalLeavingDir(dir / "out", args, 3, {"--intrinsics"});
}

TEST(CliCloud, RenderRefusesHugeImagesUpFront) {
  TempDir dir;
  WriteBytes(dir / "s.ply", PlyOf(Sphere(200, 1)));
  WriteBytes(dir / "out" / "r.png", "previous picture");
  const std::string in = (dir / "s.ply").string(), png = (dir / "out" / "r.png").string();
  ExpectRefusalLeavingDir(dir / "out", {"render", in, "-o", png, "--width", "100000", "--height", "100000"}, 3,
                          {"--width/--height"});
  ExpectRefusalLeavingDir(dir / "out", {"render", in, "-o", png, "--width", "0"}, 3, {"--width/--height"});
  ExpectRefusalLeavingDir(dir / "out",
                          {"render", in, "-o", png, "--width", "16000", "--height", "16000", "--azimuth", "0,90"}, 3,
                          {"--width/--height"});
  // Coordinates beyond what a view can frame: the file's problem.
  WriteBytes(dir / "far.ply", PlyOf(Sphere(50, 1e37, 1e38)));
  ExpectRefusalLeavingDir(dir / "out", {"render", (dir / "far.ply").string(), "-o", png}, 2, {"far.ply"});
}

TEST(CliCloud, TinyVoxelsAreRefusedNotRunUntilOutOfMemory) {
  TempDir dir;
  WriteDepthFrames(dir / "depth", 2, 320, 240);
  WriteBytes(dir / "out" / "c.ply", "previous cloud");
  WriteBytes(dir / "out" / "m.ply", "previous mesh");
  const std::vector<std::string> base = {"reconstruct", "--depth", (dir / "depth").string(), "--intrinsics",
                                         "300,300,160,120", "-o", (dir / "out" / "c.ply").string()};
  std::vector<std::string> tsdf = base;
  for (const std::string& a : {std::string("--mesh"), (dir / "out" / "m.ply").string(), std::string("--tsdf-voxel"),
                               std::string("1e-5")}) {
    tsdf.push_back(a);
  }
  // A truncation band wider than the rays allocate: refused up front.
  ExpectRefusalLeavingDir(dir / "out", tsdf, 3, {"--tsdf-trunc", "--tsdf-voxel"}, 120);
  // Within that, a frame needing more blocks than the memory cap: refused before allocating them.
  tsdf.push_back("--tsdf-trunc");
  tsdf.push_back("0.0025");
  ExpectRefusalLeavingDir(dir / "out", tsdf, 3, {"--tsdf-voxel", "0.png"}, 120);
  // filter --voxel far below the cloud's extent: the combination of file and flag.
  WriteBytes(dir / "wide.ply", PlyOf({{0, 0, 0}, {1e6, 1, 1}, {5, 5, 5}}));
  ExpectRefusalLeavingDir(dir / "out", {"filter", (dir / "wide.ply").string(), "-o", (dir / "out" / "c.ply").string(), "--voxel", "1e-9"},
                          2, {"wide.ply", "--voxel"});
}

TEST(CliCloud, HeadersClaimingFewerPointsThanTheFileHoldsAreRefused) {
  TempDir dir;
  std::string ply = PlyOf({{0, 0, 0}, {1, 0, 0}, {0, 1, 0}});
  ply.replace(ply.find("vertex 3"), 8, "vertex 2");
  WriteBytes(dir / "short.ply", ply);
  WriteBytes(dir / "short.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n0 0 0\n1 1 1\n");
  WriteBytes(dir / "out" / "f.ply", "previous cloud");
  for (const char* name : {"short.ply", "short.pcd"}) {
    ExpectRefusalLeavingDir(dir / "out", {"filter", (dir / name).string(), "-o", (dir / "out" / "f.ply").string()}, 2, {name});
  }
}

TEST(CliCloud, DisparityWithACalibrationForAnotherImageSizeIsRefused) {
  TempDir dir;
  const StereoCalibration calib = StereoCalibration::Ideal({64, 48}, 50, 31.5, 23.5, 0.1);
  SaveStereoCalibration(dir / "calib.yaml", calib);
  WritePfm(dir / "disp.pfm", cv::Mat(24, 32, CV_32F, cv::Scalar(8)));
  WriteBytes(dir / "out" / "c.ply", "previous cloud");
  ExpectRefusalLeavingDir(dir / "out",
                          {"reconstruct", "--disparity", (dir / "disp.pfm").string(), "--calib", (dir / "calib.yaml").string(),
                           "-o", (dir / "out" / "c.ply").string()},
                          2, {"disp.pfm", "calib.yaml", "32x24", "64x48"});
  // The same size works.
  WritePfm(dir / "ok.pfm", cv::Mat(48, 64, CV_32F, cv::Scalar(8)));
  ExpectSuccess(RunVitrine({"reconstruct", "--disparity", (dir / "ok.pfm").string(), "--calib", (dir / "calib.yaml").string(),
                            "-o", (dir / "ok.ply").string()}));
}

TEST(CliCloud, OddInputsGiveCleanRefusals) {
  TempDir dir;
  WriteBytes(dir / "out" / "x", "previous");
  const std::string out = (dir / "out").string();
  WriteBytes(dir / "empty.ply", "");
  WriteBytes(dir / "nan.ply", PlyOf({{0, 0, 0}, {NAN, 1, 1}, {1, 1, 1}}));
  std::string huge = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\n"
                     "property float z\nend_header\n";
  huge += std::string(24, '\0');
  WriteBytes(dir / "huge_count.ply", huge);
  for (const char* name : {"empty.ply", "nan.ply", "huge_count.ply"}) {
    const std::string in = (dir / name).string();
    ExpectRefusalLeavingDir(dir / "out", {"filter", in, "-o", out + "/f.ply", "--normals", "0.1"}, 2, {name});
    ExpectRefusalLeavingDir(dir / "out", {"mesh", in, "-o", out + "/m.ply"}, 2, {name});
    ExpectRefusalLeavingDir(dir / "out", {"render", in, "-o", out + "/r.png"}, 2, {name});
  }
  // A cloud of one point renders (a dot), filters and refuses a mesh, all without a crash.
  WriteBytes(dir / "one.ply", PlyOf({{1, 2, 3}}));
  ExpectSuccess(RunVitrine({"render", (dir / "one.ply").string(), "-o", (dir / "one.png").string()}));
  ExpectSuccess(RunVitrine({"filter", (dir / "one.ply").string(), "-o", (dir / "one_f.ply").string(), "--voxel", "0.1",
                            "--radius", "0.1", "--normals", "0.1"}));
  // measure --snap on an empty cloud names the cloud file.
  WriteBytes(dir / "pairs.csv", "label,x1,y1,z1,x2,y2,z2,true\na,0,0,0,1,0,0,1\n");
  WriteBytes(dir / "zero.ply", PlyOf({}));
  ExpectRefusalLeavingDir(dir / "out", {"measure", "--pairs", (dir / "pairs.csv").string(), "--cloud", (dir / "zero.ply").string(),
                                        "-o", out + "/m.csv"},
                          2, {"zero.ply"});
  ExpectRefusalLeavingDir(dir / "out", {"measure", "--pairs", (dir / "pairs.csv").string(), "--snap", "nan"}, 3, {"--snap"});
}

}  // namespace
}  // namespace vitrine::clitest
