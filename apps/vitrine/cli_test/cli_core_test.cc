// The CLI's shared promises (README "Commands"): exit codes, unknown commands, option validation
// by CLI11, whole-command atomic outputs, and a sweep of every command over missing, empty and
// garbage inputs (a clean refusal naming the input; no crash, hang or memory blow-up).
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "cli_test_util.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::clitest {
namespace {

using vitrine::testing::TempDir;

// A small textured stereo pair (shifted noise): enough for `stereo` to run.
void WritePair(const fs::path& left, const fs::path& right) {
  cv::Mat big(64, 96, CV_8UC3);
  cv::RNG rng(7);
  rng.fill(big, cv::RNG::UNIFORM, 0, 255);
  cv::imwrite(left.string(), big(cv::Rect(8, 0, 80, 64)));
  cv::imwrite(right.string(), big(cv::Rect(4, 0, 80, 64)));
}

TEST(CliExit, UnknownCommandIsNamedEvenWithHelp) {
  for (const std::vector<std::string>& args : {std::vector<std::string>{"nosuchcommand", "--help"},
                                               std::vector<std::string>{"nosuchcommand"},
                                               std::vector<std::string>{"eval", "nosuch", "--help"}}) {
    const RunResult r = RunVitrine(args);
    ExpectRefusal(r, 3, {"nosuch"});
    EXPECT_EQ(r.out.find("Usage"), std::string::npos) << r.command << " printed help:\n" << r.out;
  }
}

TEST(CliExit, HelpAndVersionExitZero) {
  ExpectSuccess(RunVitrine({"--help"}));
  ExpectSuccess(RunVitrine({"--version"}));
  ExpectSuccess(RunVitrine({"stereo", "--help"}));
  ExpectSuccess(RunVitrine({"eval", "detect", "--help"}));
}

TEST(CliExit, OptionValidationFailuresExitThreeNamingTheFlag) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  const std::string l = (dir / "l.png").string(), r = (dir / "r.png").string(), o = (dir / "d.pfm").string();
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--max-disp", "0"}), 3, {"--max-disp"});
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--preset", "bogus"}), 3, {"--preset"});
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--threads", "-1"}), 3, {"--threads"});
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--max-disp", "abc"}), 3, {"--max-disp"});
  ExpectRefusal(RunVitrine({"stereo", l, r, "-o", o, "--no-such-flag"}), 3, {"--no-such-flag"});
  EXPECT_FALSE(fs::exists(dir / "d.pfm"));
  fs::create_directories(dir / "depth");
  for (const std::string bad : {"nan,500,320,240", "1,2", "500,inf,320,240", "500,500,320,abc"}) {
    ExpectRefusal(RunVitrine({"reconstruct", "--depth", (dir / "depth").string(), "--intrinsics", bad, "-o",
                              (dir / "c.ply").string()}),
                  3, {"--intrinsics"});
  }
}

// A command with several outputs that fails on a later one leaves the earlier ones as they were.
TEST(CliAtomic, FailedLaterOutputLeavesEarlierOutputsUntouched) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  WriteBytes(dir / "out" / "d.pfm", "previous disparity");
  const DirSnapshot before(dir.path());
  const RunResult r = RunVitrine({"stereo", (dir / "l.png").string(), (dir / "r.png").string(), "-o",
                                  (dir / "out" / "d.pfm").string(), "--preview", (dir / "out" / "p.xyz").string(),
                                  "--max-disp", "16"});
  EXPECT_TRUE(r.exit_code == 2 || r.exit_code == 3) << r.command << "\n" << r.err;
  EXPECT_NE(r.err.find("p.xyz"), std::string::npos) << r.err;
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliAtomic, OutputThatIsAFolderIsRefusedAndNothingIsWritten) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  WriteBytes(dir / "d.pfm", "previous disparity");
  fs::create_directories(dir / "preview.png");
  const DirSnapshot before(dir.path());
  const RunResult r = RunVitrine({"stereo", (dir / "l.png").string(), (dir / "r.png").string(), "-o",
                                  (dir / "d.pfm").string(), "--preview", (dir / "preview.png").string(), "--max-disp", "16"});
  ExpectRefusal(r, 2, {"preview.png", "folder"});
  EXPECT_EQ(before.DiffTo(DirSnapshot(dir.path())), "");
}

TEST(CliAtomic, SuccessfulCommandWritesEveryOutputAndNoTemporaries) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  const RunResult r = RunVitrine({"stereo", (dir / "l.png").string(), (dir / "r.png").string(), "-o",
                                  (dir / "new" / "d.pfm").string(), "--preview", (dir / "new" / "p.png").string(),
                                  "--max-disp", "16"});
  ExpectSuccess(r);
  EXPECT_TRUE(fs::exists(dir / "new" / "d.pfm"));
  EXPECT_TRUE(fs::exists(dir / "new" / "p.png"));
  for (const auto& e : fs::directory_iterator(dir / "new")) {
    EXPECT_NE(e.path().filename().string()[0], '.') << "temporary left: " << e.path();
  }
}

TEST(CliAtomic, FailedCommandRemovesTheFoldersItCreated) {
  TempDir dir;
  WritePair(dir / "l.png", dir / "r.png");
  const RunResult r = RunVitrine({"stereo", (dir / "l.png").string(), (dir / "r.png").string(), "-o",
                                  (dir / "a" / "b" / "d.pfm").string(), "--preview", (dir / "a" / "p.xyz").string(),
                                  "--max-disp", "16"});
  EXPECT_TRUE(r.exit_code == 2 || r.exit_code == 3) << r.err;
  EXPECT_FALSE(fs::exists(dir / "a")) << "the failed command left the folder it created";
}

// Every leaf command against missing, empty and garbage files (named with the extensions the
// command reads) and a folder in the place of its inputs.
struct SweepCase {
  std::string name;
  std::vector<std::string> exts;  // extensions of the bad inputs tried
  // {IN} is replaced by the bad input, {OUT} by the test's output folder.
  std::vector<std::string> args;
};

void PrintTo(const SweepCase& c, std::ostream* os) { *os << c.name; }

std::vector<SweepCase> SweepCases() {
  return {
      {"calibrate", {".png", ".jpg"}, {"calibrate", "--left", "{IN}", "--right", "{IN}", "-o", "{OUT}/c.yaml"}},
      {"calibrate_composite", {".png"}, {"calibrate", "--composite", "{IN}", "-o", "{OUT}/c.yaml"}},
      {"rectify", {".yaml"}, {"rectify", "--calib", "{IN}", "--left", "{IN}", "--right", "{IN}", "-o", "{OUT}/r"}},
      {"split", {".png"}, {"split", "{IN}", "-o", "{OUT}/s"}},
      {"stereo", {".png", ".jpg"}, {"stereo", "{IN}", "{IN}", "-o", "{OUT}/d.pfm"}},
      {"eval_stereo", {".json"}, {"eval", "stereo", "{IN}", "--csv", "{OUT}/e.csv"}},
      {"reconstruct_disparity", {".pfm", ".yaml"}, {"reconstruct", "--disparity", "{IN}", "--calib", "{IN}", "-o", "{OUT}/c.ply"}},
      {"reconstruct_depth", {".png"}, {"reconstruct", "--depth", "{IN}", "--intrinsics", "500,500,320,240", "-o", "{OUT}/c.ply"}},
      {"filter", {".ply", ".pcd"}, {"filter", "{IN}", "-o", "{OUT}/f.ply", "--voxel", "0.01"}},
      {"mesh", {".ply", ".pcd"}, {"mesh", "{IN}", "-o", "{OUT}/m.ply"}},
      {"measure", {".ply", ".csv"}, {"measure", "--cloud", "{IN}", "--pairs", "{IN}", "-o", "{OUT}/m.csv"}},
      {"measure_chessboard", {".png", ".yaml"},
       {"measure", "--chessboard-left", "{IN}", "--chessboard-right", "{IN}", "--calib", "{IN}", "-o", "{OUT}/m.csv"}},
      {"render", {".ply", ".glb"}, {"render", "{IN}", "-o", "{OUT}/r.png", "--width", "64", "--height", "48"}},
      {"detect", {".jpg", ".mp4"}, {"detect", "{IN}", "-o", "{OUT}/d.json"}},
      {"eval_detect", {".json"}, {"eval", "detect", "--gt", "{IN}", "--pred", "{IN}", "-o", "{OUT}/e.json"}},
      {"dataset_convert", {".json", ".xml"}, {"dataset", "convert", "{IN}", "{OUT}/c.json"}},
      {"dataset_fuse", {".json"}, {"dataset", "fuse", "{IN}", "{IN}", "-o", "{OUT}/f.json"}},
      {"detect_model", {".json"}, {"detect", "--model", "{IN}", "{IN}", "-o", "{OUT}/d.json"}},
      {"dataset_filter", {".json"}, {"dataset", "filter", "{IN}", "-o", "{OUT}/f.json", "--classes", "chair"}},
      {"survey_analyze", {".csv", ".yaml"}, {"survey", "analyze", "{IN}", "-g", "{IN}", "-o", "{OUT}/s"}},
      {"mapping_tum", {".txt"}, {"mapping", "tum", "{IN}", "-o", "{OUT}/m.csv"}},
      {"mapping_fit", {".csv"}, {"mapping", "fit", "--csv", "{IN}", "-o", "{OUT}/m.json"}},
      {"mapping_predict", {".json", ".csv"}, {"mapping", "predict", "--model-file", "{IN}", "--csv", "{IN}", "-o", "{OUT}/p.csv"}},
      {"mapping_eval", {".csv"}, {"mapping", "eval", "--csv", "{IN}", "--table", "{OUT}/m.md"}},
      {"yaw_estimate", {".png"}, {"yaw", "estimate", "{IN}", "--box", "1", "1", "10", "10", "-o", "{OUT}/y.png"}},
      {"twin_run", {".mp4", ".png"}, {"twin", "run", "--source", "{IN}", "-o", "{OUT}/t"}},
  };
}

std::vector<std::string> Fill(const std::vector<std::string>& args, const std::string& in, const std::string& out) {
  std::vector<std::string> filled;
  for (std::string a : args) {
    for (auto [key, value] : {std::pair<std::string, std::string>{"{IN}", in}, {"{OUT}", out}}) {
      for (std::size_t p; (p = a.find(key)) != std::string::npos;) a.replace(p, key.size(), value);
    }
    filled.push_back(a);
  }
  return filled;
}

class CliSweep : public ::testing::TestWithParam<SweepCase> {};

TEST_P(CliSweep, RefusesMissingEmptyAndGarbageInputsCleanly) {
  const SweepCase& c = GetParam();
  TempDir dir;
  const fs::path out = dir / "out";
  fs::create_directories(out);
  WriteBytes(out / "keep.txt", "existing output");
  std::vector<fs::path> bad;
  for (const std::string& ext : c.exts) {
    bad.push_back(dir / ("missing" + ext));
    WriteBytes(dir / ("empty" + ext), "");
    bad.push_back(dir / ("empty" + ext));
    std::string garbage;
    cv::RNG rng(static_cast<std::uint64_t>(ext.size() * 131 + ext[1]));
    for (int i = 0; i < 3000; ++i) garbage += static_cast<char>(rng.uniform(0, 256));
    WriteBytes(dir / ("garbage" + ext), garbage);
    bad.push_back(dir / ("garbage" + ext));
  }
  fs::create_directories(dir / "a_folder");
  bad.push_back(dir / "a_folder");
  const DirSnapshot before(out);
  for (const fs::path& in : bad) {
    SCOPED_TRACE(c.name + " on " + in.filename().string());
    const RunResult r = RunVitrine(Fill(c.args, in.string(), out.string()), 60, 4096);
    EXPECT_FALSE(r.timed_out) << r.command;
    EXPECT_EQ(r.signal, 0) << r.command << "\n" << r.err;
    EXPECT_TRUE(r.exit_code == 2 || r.exit_code == 3) << r.command << " exited " << r.exit_code << "\n" << r.err;
    // The message names the bad input (or, for an option problem, a flag).
    const bool names_input = r.err.find(in.filename().string()) != std::string::npos;
    const bool names_flag = r.exit_code == 3 && r.err.find("--") != std::string::npos;
    EXPECT_TRUE(names_input || names_flag) << r.command << "\nstderr: " << r.err;
    EXPECT_EQ(r.err.find("internal error"), std::string::npos) << r.command << "\n" << r.err;
  }
  EXPECT_EQ(before.DiffTo(DirSnapshot(out)), "");
}

INSTANTIATE_TEST_SUITE_P(EveryCommand, CliSweep, ::testing::ValuesIn(SweepCases()),
                         [](const ::testing::TestParamInfo<SweepCase>& info) { return info.param.name; });

}  // namespace
}  // namespace vitrine::clitest
