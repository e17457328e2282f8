#include <fmt/format.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <atomic>
#include <numeric>
#include <vector>

#include "vitrine/core/enum_names.h"
#include "vitrine/core/error.h"
#include "vitrine/core/host_info.h"
#include "vitrine/core/parallel.h"
#include "vitrine/core/progress.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/core/trajectory_io.h"
#include "vitrine/core/yaml_input.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine {
namespace {

TEST(Progress, EtaFromMeanRate) {
  EXPECT_DOUBLE_EQ(Progress::EstimateSecondsLeft(25, 100, 10.0), 30.0);
  EXPECT_LT(Progress::EstimateSecondsLeft(0, 100, 10.0), 0);
  EXPECT_EQ(Progress::EstimateSecondsLeft(100, 100, 10.0), 0);
  EXPECT_EQ(Progress::FormatDuration(75), "1m15s");
  EXPECT_EQ(Progress::FormatDuration(-1), "?");
}

TEST(Progress, CountsFromManyThreads) {
  Progress p("test", 1000);
  ParallelFor(1000, 4, [&](int b, int e) {
    for (int i = b; i < e; ++i) p.Advance();
  });
  EXPECT_EQ(p.done(), 1000u);
}

TEST(ParallelFor, CoversRangeOnceAndRethrows) {
  std::vector<int> hits(1003, 0);
  ParallelFor(1003, 3, [&](int b, int e) {
    for (int i = b; i < e; ++i) ++hits[i];
  });
  EXPECT_EQ(std::accumulate(hits.begin(), hits.end(), 0), 1003);
  EXPECT_EQ(*std::min_element(hits.begin(), hits.end()), 1);
  EXPECT_THROW(ParallelFor(10, 2, [](int, int) { throw Error("boom"); }), Error);
}

TEST(ProblemList, ListsEveryProblem) {
  ProblemList p("stereo options");
  p.Require(true, "fine");
  p.Require(false, "max_disp must be positive");
  p.Require(false, "block size must be odd");
  try {
    p.ThrowIfAny();
    FAIL();
  } catch (const OptionsError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("2 problems"), std::string::npos);
    EXPECT_NE(m.find("max_disp"), std::string::npos);
    EXPECT_NE(m.find("block size"), std::string::npos);
  }
}

TEST(StereoCalibrationIo, RoundTripIsReadableByPlainFileStorage) {
  testing::TempDir dir;
  auto c = StereoCalibration::Ideal({640, 480}, 500, 320, 240, 0.12);
  SaveStereoCalibration(dir / "calib.yaml", c);
  auto back = LoadStereoCalibration(dir / "calib.yaml");
  EXPECT_EQ(back.image_size, c.image_size);
  EXPECT_NEAR(cv::norm(back.K1 - c.K1), 0, 1e-12);
  EXPECT_NEAR(back.BaselineX(), -0.12, 1e-12);
  EXPECT_NEAR(back.RectifiedFocal(), 500, 1e-12);
  cv::FileStorage fs((dir / "calib.yaml").string(), cv::FileStorage::READ);
  cv::Mat q;
  fs["Q"] >> q;
  EXPECT_NEAR(q.at<double>(3, 2), 1 / 0.12, 1e-9);
}

TEST(StereoCalibrationIo, RejectsMissingNanAndWrongShapes) {
  testing::TempDir dir;
  auto expect_error = [&](const std::string& yaml, const std::string& needle) {
    WriteFileAtomically(dir / "bad.yaml", "%YAML:1.0\n---\n" + yaml);
    try {
      LoadStereoCalibration(dir / "bad.yaml");
      ADD_FAILURE() << "accepted: " << needle;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.yaml"), std::string::npos);
    }
  };
  const std::string K = "!!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [500., 0., 320., 0., 500., 240., 0., 0., 1.]\n";
  const std::string D = "!!opencv-matrix\n   rows: 1\n   cols: 5\n   dt: d\n   data: [0., 0., 0., 0., 0.]\n";
  const std::string R = "!!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [1., 0., 0., 0., 1., 0., 0., 0., 1.]\n";
  const std::string T = "!!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [-0.1, 0., 0.]\n";
  const std::string size = "image_width: 640\nimage_height: 480\n";
  expect_error(size + "K1: " + K + "D1: " + D + "K2: " + K + "D2: " + D + "R: " + R, "missing field T");
  expect_error(size + "K1: " + K + "D1: " + D + "K2: " + K + "D2: " + D + "R: " + R +
                   "T: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [.NaN, 0., 0.]\n",
               "NaN");
  expect_error(size + "K1: " + T + "D1: " + D + "K2: " + K + "D2: " + D + "R: " + R + "T: " + T, "K1 must be 3x3");
  expect_error("K1: " + K, "image_width");
  WriteFileAtomically(dir / "bad.yaml", "this is : not [ yaml");
  EXPECT_THROW(LoadStereoCalibration(dir / "bad.yaml"), InputError);
  // Sizes that would make every user of the calibration allocate gigabytes.
  const std::string rest = "K1: " + K + "D1: " + D + "K2: " + K + "D2: " + D + "R: " + R + "T: " + T;
  expect_error("image_width: 100000\nimage_height: 100000\n" + rest, "beyond the limit");
  expect_error("image_width: 640\nimage_height: 100000\n" + rest, "beyond the limit");
}

TEST(StereoCalibrationIo, TopLevelListIsAnInputErrorNamingTheFile) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "list.yaml", "%YAML:1.0\n---\n- 1\n- 2\n");
  try {
    LoadStereoCalibration(dir / "list.yaml");
    ADD_FAILURE() << "a list was accepted as a calibration";
  } catch (const InputError& e) {  // not a raw cv::Exception
    EXPECT_NE(std::string(e.what()).find("list.yaml"), std::string::npos) << e.what();
  }
  WriteFileAtomically(dir / "empty.yaml", "\n");
  EXPECT_THROW(LoadStereoCalibration(dir / "empty.yaml"), InputError);
}

// Found by fuzz/stereo_calibration_fuzz: the declared rows x cols were allocated before the data
// was read, so a matrix claiming 3 x 2^29 doubles ended in an out-of-memory abort.
TEST(StereoCalibrationIo, HugeDeclaredMatrixIsAnInputError) {
  for (const std::string cols : {"536870912", "-3", "x", "17"}) {
    const std::string yaml = "%YAML:1.0\n---\nimage_width: 640\nimage_height: 480\nK1: !!opencv-matrix\n   rows: 3\n"
                             "   cols: " + cols + "\n   dt: d\n   data: [ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]\n";
    try {
      ParseStereoCalibration(yaml, "huge.yaml");
      ADD_FAILURE() << "cols " << cols << " accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.input(), "huge.yaml");
      EXPECT_NE(std::string(e.what()).find("K1"), std::string::npos) << e.what();
      // Refused from the declared shape, before any allocation (not an allocation or size error).
      EXPECT_NE(std::string(e.what()).find("rows and cols"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("line 5"), std::string::npos) << e.what();
    }
  }
}

// Found by fuzz/stereo_calibration_fuzz: OpenCV's YAML parser throws std::length_error (not a
// cv::Exception) on this input, which escaped as an internal error.
TEST(StereoCalibrationIo, ParserStdExceptionIsAnInputError) {
  try {
    ParseStereoCalibration("%YAML:1.\n   s:4\n   :", "broken.yaml");
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), "broken.yaml");
  }
}

namespace calib_yaml {

std::string Matrix(int rows, int cols, const std::string& data, const std::string& dt = "d") {
  return fmt::format("!!opencv-matrix\n   rows: {}\n   cols: {}\n   dt: {}\n   data: {}\n", rows, cols, dt, data);
}
const std::string kK = Matrix(3, 3, "[ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]");
const std::string kD = Matrix(1, 5, "[ 0., 0., 0., 0., 0. ]");
const std::string kR = Matrix(3, 3, "[ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]");
const std::string kT = Matrix(3, 1, "[ -0.1, 0., 0. ]");
std::string Fields(const std::string& K1) {
  return "image_width: 640\nimage_height: 480\nK1: " + K1 + "D1: " + kD + "K2: " + kK + "D2: " + kD + "R: " + kR +
         "T: " + kT;
}

std::string ErrorOf(const std::string& text) {
  try {
    ParseStereoCalibration(text, "calib.yaml");
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), "calib.yaml");
    return e.what();
  }
  ADD_FAILURE() << "accepted: " << text;
  return "";
}

}  // namespace calib_yaml

// OpenCV FileStorage YAML starts with "%YAML:1.0", which is not YAML 1.2 directive syntax; yaml-cpp
// reads the file after that line. Files without it, or with "%YAML 1.2", are read too.
TEST(StereoCalibrationIo, ReadsOpenCvHeaderAndHeaderlessYaml) {
  using namespace calib_yaml;
  for (const std::string header : {"%YAML:1.0\n---\n", "%YAML:1.0\r\n---\r\n", "%YAML 1.2\n---\n", "---\n", ""}) {
    const StereoCalibration c = ParseStereoCalibration(header + Fields(kK) + "rms_px: 0.25\n", "calib.yaml");
    EXPECT_EQ(c.image_size, cv::Size(640, 480)) << header;
    EXPECT_EQ(c.K1.at<double>(0, 2), 320) << header;
    EXPECT_EQ(c.rms_px, 0.25) << header;
  }
  EXPECT_NE(ErrorOf("%YAML:2.x\n---\n" + Fields(kK)).find("header"), std::string::npos);
}

TEST(StereoCalibrationIo, ReadsFlowAndBlockDataSequencesAndJson) {
  using namespace calib_yaml;
  const std::string flow_multiline = Matrix(3, 3, "[ 500., 0., 320., 0.,\n       500., 240., 0., 0., 1. ]");
  const std::string block = Matrix(3, 3, "\n      - 500.\n      - 0\n      - 320\n      - 0\n      - 5e2\n      - 240.\n"
                                         "      - 0.\n      - 0.\n      - 1\n");
  const std::string floats = Matrix(3, 3, "[ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]", "f");
  for (const std::string& K1 : {flow_multiline, block, floats}) {
    const StereoCalibration c = ParseStereoCalibration("%YAML:1.0\n---\n" + Fields(K1), "calib.yaml");
    EXPECT_EQ(c.K1.type(), CV_64F);
    EXPECT_EQ(c.K1.at<double>(1, 1), 500) << K1;
    EXPECT_EQ(c.K1.at<double>(1, 2), 240) << K1;
  }
  // OpenCV's JSON FileStorage (JSON is YAML flow style).
  auto json_mat = [](int rows, int cols, const std::string& data) {
    return fmt::format("{{\"type_id\": \"opencv-matrix\", \"rows\": {}, \"cols\": {}, \"dt\": \"d\", \"data\": [{}]}}", rows,
                       cols, data);
  };
  const std::string K = json_mat(3, 3, "500,0,320,0,500,240,0,0,1"), D = json_mat(1, 5, "0,0,0,0,0");
  const std::string json = "{\n\t\"image_width\": 640,\"image_height\":480, \"K1\": " + K + ", \"D1\": " + D +
                           ", \"K2\": " + K + ", \"D2\": " + D + ", \"R\": " + json_mat(3, 3, "1,0,0,0,1,0,0,0,1") +
                           ", \"T\": " + json_mat(1, 3, "-0.1,0,0") + "}\n";
  const StereoCalibration c = ParseStereoCalibration(json, "calib.json");
  EXPECT_NEAR(c.BaselineX(), -0.1, 1e-15);
  EXPECT_EQ(c.T.rows, 3);
}

TEST(StereoCalibrationIo, MalformedMatricesNameTheFieldAndLine) {
  using namespace calib_yaml;
  const std::string h = "%YAML:1.0\n---\n";
  std::string m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., 500., 240., 0., 0. ]")));
  EXPECT_NE(m.find("K1: data has 8 values, rows x cols is 3 x 3 = 9 (line 5)"), std::string::npos) << m;
  m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., 500., 240., 0., 0., 1., 1. ]")));
  EXPECT_NE(m.find("data has 10 values"), std::string::npos) << m;
  m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]", "q")));
  EXPECT_NE(m.find("K1: dt must be one of"), std::string::npos) << m;
  m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., 500., 240., 0., 0., 1. ]", "3d")));
  EXPECT_NE(m.find("K1 must have one channel"), std::string::npos) << m;
  m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., five, 240., 0., 0., 1. ]")));
  EXPECT_NE(m.find("K1: data value 5 is not a number"), std::string::npos) << m;
  m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., 500., .Inf, 0., 0., 1. ]")));
  EXPECT_NE(m.find("K1 contains NaN or infinite values"), std::string::npos) << m;
  m = ErrorOf(h + Fields(Matrix(3, 3, "[ 500., 0., 320., 0., 500., 1e999, 0., 0., 1. ]")));
  EXPECT_NE(m.find("K1: data value 6 is not a number"), std::string::npos) << m;
  m = ErrorOf(h + Fields("[ 1, 2, 3 ]\n"));
  EXPECT_NE(m.find("field K1 is not a matrix"), std::string::npos) << m;
  m = ErrorOf(h + Fields(kK) + "rms_px: [1]\n");
  EXPECT_NE(m.find("rms_px must be a number"), std::string::npos) << m;
}

// Found by fuzz/stereo_calibration_fuzz (/work/notes/fuzz_findings/stereo_calibration_opencv_yaml_segv*.yaml):
// OpenCV 4.6's FileStorage (format sniffed as XML) read address 0 on these. XML calibration files
// are refused now: no FileStorage parser sees untrusted text.
TEST(StereoCalibrationIo, XmlFilesThatCrashedOpenCvAreInputErrors) {
  const std::string segv = "<?xml version=" + std::string(106, '\0') + "\"1.0\"?>\n<opencv_storage>\n<image_verspen";
  const std::string segv2 =
      std::string("<?xml version=\0\0\"10.\"?>\n<opencv_storage>\n<image_width>640</image_width>\n", 72) +
      "<image_height>480</image_height>\n<K1 type_id=\"opencv-matrix\"><rows>3</rows><cols>3</cols><dt><dtd>/"
      "<data>500 0 320 0 500 240 0 0 1</data></K1>\n</opencv_storage>\n";
  ASSERT_EQ(segv.size(), 159u);
  ASSERT_EQ(segv2.size(), 233u);
  for (const std::string& text : {segv, segv2}) {
    const std::string m = calib_yaml::ErrorOf(text);
    EXPECT_NE(m.find("XML calibration files are not read"), std::string::npos) << m;
  }
}

// yaml-cpp's parser is recursive: deep nesting is refused before it runs.
TEST(StereoCalibrationIo, DeepNestingIsAnInputError) {
  const std::string flow = "%YAML:1.0\n---\nimage_width: " + std::string(100000, '[');
  EXPECT_NE(calib_yaml::ErrorOf(flow).find("nesting deeper than 64"), std::string::npos);
  std::string block = "image_width:\n";
  for (int i = 0; i < 200; ++i) block += std::string(static_cast<size_t>(i + 1), ' ') + "a:\n";
  EXPECT_NE(calib_yaml::ErrorOf(block).find("block nesting deeper than 64"), std::string::npos);
  std::string dashes = "image_width: 640\nx:\n";
  for (int i = 0; i < 100000; ++i) dashes += "- ";
  EXPECT_NE(calib_yaml::ErrorOf(dashes + "1\n").find("nesting deeper than 64"), std::string::npos);
  // 64 levels are fine for the scan (and refused later as not a calibration).
  const std::string ok = "%YAML:1.0\n---\nimage_width: " + std::string(64, '[') + std::string(64, ']') + "\n";
  EXPECT_NE(calib_yaml::ErrorOf(ok).find("image_width"), std::string::npos);
  // Brackets in comments and quoted scalars are not nesting.
  const std::string quoted = "# " + std::string(100, '[') + "\n" + "note: \"" + std::string(100, '{') + "\"\n" +
                             calib_yaml::Fields(calib_yaml::kK);
  EXPECT_EQ(ParseStereoCalibration(quoted, "calib.yaml").image_size.width, 640);
}

TEST(YamlInput, RefusesFilesOverTheSizeLimit) {
  const std::string big(kMaxYamlBytes + 1, ' ');
  try {
    ParseUntrustedYaml(big, "big.yaml");
    ADD_FAILURE() << "accepted";
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), "big.yaml");
    EXPECT_NE(std::string(e.what()).find("16 MiB"), std::string::npos) << e.what();
  }
}

TEST(TrajectoryIo, TumAndKittiRoundTrip) {
  testing::TempDir dir;
  Trajectory t;
  for (int i = 0; i < 3; ++i) {
    StampedPose p;
    p.timestamp = 10 + i * 0.1;
    p.world_from_camera = Eigen::Translation3d(i, 2 * i, -i) * Eigen::AngleAxisd(0.3 * i, Eigen::Vector3d(0, 1, 1).normalized());
    t.push_back(p);
  }
  WriteTumTrajectory(dir / "t.txt", t);
  WriteKittiTrajectory(dir / "k.txt", t);
  for (const auto& back : {ReadTumTrajectory(dir / "t.txt"), ReadKittiTrajectory(dir / "k.txt")}) {
    ASSERT_EQ(back.size(), 3u);
    for (int i = 0; i < 3; ++i) EXPECT_NEAR((back[i].world_from_camera.matrix() - t[i].world_from_camera.matrix()).norm(), 0, 1e-6);
  }
  WriteFileAtomically(dir / "bad.txt", "1 2 3\n");
  EXPECT_THROW(ReadTumTrajectory(dir / "bad.txt"), InputError);
}

TEST(TrajectoryIo, EmptyAndUnsortedFilesSayWhatIsWrong) {
  auto message = [](auto&& parse) -> std::string {
    try {
      parse();
    } catch (const InputError& e) {
      return e.what();
    }
    return "(accepted)";
  };
  const std::string pose = " 0 0 0 0 0 0 1\n";
  EXPECT_NE(message([&] { ParseTumTrajectory("# only a comment\n", "poses.txt"); }).find("poses.txt: no poses"),
            std::string::npos);
  EXPECT_NE(message([&] { ParseKittiTrajectory("", "k.txt"); }).find("k.txt: no poses"), std::string::npos);
  const std::string unsorted = message([&] { ParseTumTrajectory("2" + pose + "# c\n1" + pose, "poses.txt"); });
  EXPECT_NE(unsorted.find("poses.txt"), std::string::npos) << unsorted;
  EXPECT_NE(unsorted.find("line 3"), std::string::npos) << unsorted;
  EXPECT_NE(unsorted.find("line 1"), std::string::npos) << unsorted;  // where the previous one is
  EXPECT_NE(message([&] { ParseTumTrajectory("1" + pose + "1" + pose, "poses.txt"); }).find("line 2"), std::string::npos);
  EXPECT_EQ(ParseTumTrajectory("1" + pose + "1.5" + pose, "poses.txt").size(), 2u);
}

}  // namespace
}  // namespace vitrine

namespace vitrine {
namespace {

enum class Fruit { kApple, kPear, kPlum };
constexpr std::array<EnumName<Fruit>, 2> kFruitNames{{{Fruit::kApple, "apple"}, {Fruit::kPear, "pear"}}};

TEST(EnumNames, ParseAndPrintFromOneTable) {
  EXPECT_EQ(ParseEnum(kFruitNames, "pear", "fruit"), Fruit::kPear);
  EXPECT_EQ(EnumToString(kFruitNames, Fruit::kApple), "apple");
  EXPECT_EQ(EnumToString(kFruitNames, Fruit::kPlum), "?");
  try {
    ParseEnum(kFruitNames, "kiwi", "fruit");
    FAIL() << "kiwi parsed";
  } catch (const OptionsError& e) {
    EXPECT_NE(std::string(e.what()).find("unknown fruit 'kiwi' (valid: apple, pear)"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace vitrine

TEST(HostInfo, NamesCpuThreadsAndLoad) {
  const std::string h = vitrine::DescribeHost();
  EXPECT_NE(h.find("hardware threads"), std::string::npos) << h;
  EXPECT_NE(h.find("load average"), std::string::npos) << h;
  EXPECT_EQ(h.find("unknown CPU"), std::string::npos) << h;  // Linux has /proc/cpuinfo
  const double c0 = vitrine::ProcessCpuSeconds();
  volatile double x = 0;
  for (int i = 0; i < 20000000; ++i) x = x + i * 1e-9;
  EXPECT_GT(vitrine::ProcessCpuSeconds(), c0);
}
