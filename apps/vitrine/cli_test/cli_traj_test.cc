// `vitrine eval traj`: a good run on evo's test trajectories (numbers, report, plot), and bad
// inputs and options refused (exit 2 bad input / 3 bad option) naming the file or the flag, with
// outputs left as they were.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "cli_test_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::clitest {
namespace {

using vitrine::testing::SharedData;
using vitrine::testing::TempDir;

std::string Evo(const std::string& name) { return SharedData("slam/evo_test_trajectories/" + name).string(); }

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string kTum = "# t tx ty tz qx qy qz qw\n1.00 0 0 0 0 0 0 1\n1.10 1 0 0 0 0 0 1\n1.20 1 1 0 0 0 0 1\n"
                         "1.30 0 1 0.5 0 0 0 1\n1.40 0 0 1 0 0 0 1\n";

TEST(CliTraj, EvoFr1XyzReportAndPlot) {
  TempDir dir;
  const RunResult r = RunVitrine({"eval", "traj", Evo("freiburg1_xyz-groundtruth.txt"), Evo("freiburg1_xyz-rgbdslam.txt"),
                                  "-o", (dir / "report.json").string(), "--plot", (dir / "plot.png").string()},
                                 120);
  ExpectSuccess(r);
  EXPECT_NE(r.out.find("ATE"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("0.013473"), std::string::npos) << r.out;  // meta.json reference rmse 0.0135 m
  EXPECT_NE(r.out.find("786"), std::string::npos) << r.out;
  const nlohmann::json json = nlohmann::json::parse(Slurp(dir / "report.json"));
  EXPECT_NEAR(json["ate_m"]["rmse"].get<double>(), 0.0135, 1e-4);
  EXPECT_NEAR(json["ate_m"]["median"].get<double>(), 0.0112, 1e-4);
  EXPECT_EQ(json["association"]["pairs"].get<int>(), 786);
  EXPECT_EQ(json["alignment"]["method"].get<std::string>(), "se3");
  const cv::Mat plot = cv::imread((dir / "plot.png").string());
  EXPECT_EQ(plot.cols, 1000);
  EXPECT_EQ(plot.rows, 800);
}

TEST(CliTraj, KittiIndexMatchedAndRpeInMetres) {
  const RunResult r = RunVitrine({"eval", "traj", Evo("KITTI_00_gt.txt"), Evo("KITTI_00_ORB.txt"), "--rpe-delta", "10",
                                  "--rpe-unit", "m"},
                                 120);
  ExpectSuccess(r);
  EXPECT_NE(r.out.find("1.303450"), std::string::npos) << r.out;  // evo: APE rmse 1.3034497
  EXPECT_NE(r.out.find("0.226261"), std::string::npos) << r.out;  // evo: RPE 10 m rmse 0.2262613
  // With the sequence's times.txt both files get real timestamps: the same numbers.
  const RunResult t = RunVitrine({"eval", "traj", Evo("KITTI_00_gt.txt"), Evo("KITTI_00_ORB.txt"), "--times",
                                  Evo("KITTI_00_gt_times.txt")},
                                 120);
  ExpectSuccess(t);
  EXPECT_NE(t.out.find("1.303450"), std::string::npos) << t.out;
}

TEST(CliTraj, MissingAndMalformedFilesNamed) {
  TempDir dir;
  WriteBytes(dir / "gt.txt", kTum);
  WriteBytes(dir / "nan.txt", "1.0 0 0 nan 0 0 0 1\n");
  WriteBytes(dir / "odd.txt", "1.0 2.0 3.0\n");
  WriteBytes(dir / "report.json", "previous");
  const DirSnapshot before(dir.path());
  const std::string gt = (dir / "gt.txt").string(), report = (dir / "report.json").string();
  ExpectRefusal(RunVitrine({"eval", "traj", gt, (dir / "absent.txt").string(), "-o", report}), 2, {"absent.txt"});
  ExpectRefusal(RunVitrine({"eval", "traj", (dir / "absent.txt").string(), gt, "-o", report}), 2, {"absent.txt"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, (dir / "nan.txt").string(), "-o", report}), 2, {"nan.txt"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, (dir / "odd.txt").string(), "-o", report}), 2, {"odd.txt"});
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliTraj, NoOverlapAndTooFewPairsNamed) {
  TempDir dir;
  WriteBytes(dir / "gt.txt", kTum);
  WriteBytes(dir / "late.txt", "100.0 0 0 0 0 0 0 1\n100.1 1 0 0 0 0 0 1\n100.2 1 1 0 0 0 0 1\n");
  WriteBytes(dir / "two.txt", "1.0 0 0 0 0 0 0 1\n1.1 1 0 0 0 0 0 1\n");
  WriteBytes(dir / "report.json", "previous");
  WriteBytes(dir / "plot.png", "previous");
  const DirSnapshot before(dir.path());
  const std::string gt = (dir / "gt.txt").string();
  const std::vector<std::string> outs = {"-o", (dir / "report.json").string(), "--plot", (dir / "plot.png").string()};
  auto args = [&](const std::vector<std::string>& head) {
    std::vector<std::string> a = head;
    a.insert(a.end(), outs.begin(), outs.end());
    return a;
  };
  ExpectRefusal(RunVitrine(args({"eval", "traj", gt, (dir / "late.txt").string()})), 2, {"late.txt", "--max-dt"});
  ExpectRefusal(RunVitrine(args({"eval", "traj", gt, (dir / "two.txt").string()})), 2, {"two.txt", "--align se3"});
  ExpectRefusal(RunVitrine(args({"eval", "traj", gt, (dir / "two.txt").string(), "--align", "sim3"})), 2,
                {"two.txt", "--align sim3"});
  // --align none works with two pairs, but a delta of 5 frames gives no RPE pair.
  ExpectRefusal(RunVitrine(args({"eval", "traj", gt, (dir / "two.txt").string(), "--align", "none", "--rpe-delta", "5"})),
                3, {"--rpe-delta"});
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliTraj, KittiWithoutTimesAgainstTumOrUnequalLength) {
  TempDir dir;
  WriteBytes(dir / "gt.txt", kTum);
  WriteBytes(dir / "k3.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 1 0 0 1 0\n");
  WriteBytes(dir / "k2.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 0\n");
  WriteBytes(dir / "times2.txt", "1.0\n1.1\n");
  ExpectRefusal(RunVitrine({"eval", "traj", (dir / "gt.txt").string(), (dir / "k3.txt").string()}), 2,
                {"k3.txt", "--times"});
  ExpectRefusal(RunVitrine({"eval", "traj", (dir / "k3.txt").string(), (dir / "k2.txt").string()}), 2, {"k2.txt"});
  ExpectRefusal(RunVitrine({"eval", "traj", (dir / "k3.txt").string(), (dir / "k2.txt").string(), "--times",
                            (dir / "times2.txt").string()}),
                2, {"times2.txt"});
  ExpectRefusal(RunVitrine({"eval", "traj", (dir / "gt.txt").string(), (dir / "gt.txt").string(), "--times",
                            (dir / "times2.txt").string()}),
                3, {"--times"});
}

TEST(CliTraj, BadOptionsNamed) {
  TempDir dir;
  WriteBytes(dir / "gt.txt", kTum);
  WriteBytes(dir / "report.json", "previous");
  const DirSnapshot before(dir.path());
  const std::string gt = (dir / "gt.txt").string(), report = (dir / "report.json").string();
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--align", "se4", "-o", report}), 3, {"--align"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--max-dt", "-1", "-o", report}), 3, {"--max-dt"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--max-dt", "nan", "-o", report}), 3, {"--max-dt"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--offset", "inf", "-o", report}), 3, {"--offset"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--rpe-delta", "0", "-o", report}), 3, {"--rpe-delta"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--rpe-delta", "1.5", "-o", report}), 3, {"--rpe-delta"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--rpe-unit", "km", "-o", report}), 3, {"--rpe-unit"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "--plot", (dir / "plot.txt").string(), "-o", report}), 3, {"--plot"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt, gt, "-o", gt}), 3, {"-o"});
  ExpectRefusal(RunVitrine({"eval", "traj", gt}), 3, {"est"});
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

}  // namespace
}  // namespace vitrine::clitest
