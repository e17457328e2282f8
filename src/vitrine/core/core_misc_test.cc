#include <gtest/gtest.h>

#include <atomic>
#include <numeric>
#include <vector>

#include "vitrine/core/enum_names.h"
#include "vitrine/core/error.h"
#include "vitrine/core/parallel.h"
#include "vitrine/core/progress.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/core/trajectory_io.h"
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
  const std::string header = "<?xml version=\"1.0\"?>\n<opencv_storage>\n<image_width>640</image_width>\n"
                             "<image_height>480</image_height>\n";
  for (const std::string cols : {"536870912", "-3", "x"}) {
    const std::string xml = header + "<K1 type_id=\"opencv-matrix\"><rows>3</rows><cols>" + cols +
                            "</cols><dt>d</dt><data>500 0 320 0 500 240 0 0 1</data></K1>\n</opencv_storage>\n";
    try {
      ParseStereoCalibration(xml, "huge.xml");
      ADD_FAILURE() << "cols " << cols << " accepted";
    } catch (const InputError& e) {
      EXPECT_EQ(e.input(), "huge.xml");
      EXPECT_NE(std::string(e.what()).find("K1"), std::string::npos) << e.what();
      // Refused from the declared shape, before any allocation (not an allocation or size error).
      EXPECT_NE(std::string(e.what()).find("rows and cols"), std::string::npos) << e.what();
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
