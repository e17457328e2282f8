#include "vitrine/slam/sequence.h"

#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <opencv2/features2d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>

#include "vitrine/core/error.h"
#include "vitrine/core/image_io.h"
#include "vitrine/core/stereo_calibration.h"
#include "vitrine/slam/sequence_internal.h"
#include "vitrine/synth/scene.h"
#include "vitrine/synth/sequence.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine::slam {
namespace {

using vitrine::testing::SharedData;
using vitrine::testing::TempDir;

// The message of the InputError `f` throws ("" and a test failure when it throws none).
template <typename F>
std::string InputErrorOf(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError";
  return "";
}

template <typename F>
std::string OptionsErrorOf(F&& f) {
  try {
    f();
  } catch (const OptionsError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no OptionsError";
  return "";
}

// Captures what spdlog logs while alive (the default logger is swapped and restored).
class LogCapture {
 public:
  LogCapture() : sink_(std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(256)), previous_(spdlog::default_logger()) {
    auto logger = std::make_shared<spdlog::logger>("capture", sink_);
    logger->set_level(spdlog::level::debug);
    logger->set_pattern("%l %v");
    spdlog::set_default_logger(logger);
  }
  ~LogCapture() { spdlog::set_default_logger(previous_); }
  std::vector<std::string> Warnings() const {
    std::vector<std::string> out;
    for (const std::string& m : sink_->last_formatted()) {
      if (m.rfind("warning", 0) == 0) out.push_back(m);
    }
    return out;
  }

 private:
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink_;
  std::shared_ptr<spdlog::logger> previous_;
};

std::vector<std::vector<std::string>> DataRows(const fs::path& file) {
  std::istringstream in(ReadFile(file));
  std::vector<std::vector<std::string>> rows;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream t(line);
    std::vector<std::string> row;
    for (std::string s; t >> s;) row.push_back(s);
    rows.push_back(row);
  }
  return rows;
}

SequenceOptions Tum(const fs::path& dir) {
  SequenceOptions o;
  o.kind = DatasetKind::kTum;
  o.mode = SensorMode::kRgbd;
  o.path = dir;
  return o;
}

// ---------------------------------------------------------------- options

TEST(SequenceOptions, ChecksNameTheFlags) {
  SequenceOptions o = Tum("somewhere");
  EXPECT_NO_THROW(o.Check());
  auto with = [&](auto change) {
    SequenceOptions c = o;
    change(c);
    return OptionsErrorOf([&] { c.Check(); });
  };
  EXPECT_NE(with([](SequenceOptions& c) { c.path.clear(); }).find("--dataset"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.kind = DatasetKind::kKitti; }).find("--mode rgbd"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.kind = DatasetKind::kEuroc; }).find("--mode"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.mode = SensorMode::kStereo; }).find("--mode"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) {
              c.kind = DatasetKind::kKitti;
              c.mode = SensorMode::kStereo;
              c.associations = "a.txt";
            }).find("--associations"),
            std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) {
              c.kind = DatasetKind::kKitti;
              c.mode = SensorMode::kStereo;
              c.calibration = "c.yaml";
            }).find("--calib"),
            std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) {
              c.kind = DatasetKind::kComposite;
              c.mode = SensorMode::kStereo;
            }).find("--calib"),
            std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.intrinsics = {500, 500, 320, 240, 0.1}; }).find("--intrinsics"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.intrinsics = {0, 500, 320, 240}; }).find("--intrinsics"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.intrinsics = {500, -1, 320, 240}; }).find("--intrinsics"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) {
              c.intrinsics = {500, 500, 320, 240};
              c.calibration = "c.yaml";
            }).find("--intrinsics and --calib"),
            std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.max_frames = -1; }).find("--max-frames"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.first_frame = -2; }).find("--first-frame"), std::string::npos);
  EXPECT_NE(with([](SequenceOptions& c) { c.depth_scale = 0; }).find("--depth-scale"), std::string::npos);
  SequenceOptions ok = o;
  ok.intrinsics = {500, 501, 320, 240, 0.1, -0.2, 0.001, 0.002, 0.03};
  EXPECT_NO_THROW(ok.Check());
}

TEST(SequenceOptions, NamesParseAndPrint) {
  for (const char* n : {"tum", "euroc", "kitti", "synth", "composite"}) EXPECT_EQ(ToString(ParseDatasetKind(n)), n);
  for (const char* n : {"rgbd", "stereo"}) EXPECT_EQ(ToString(ParseSensorMode(n)), n);
  EXPECT_NE(OptionsErrorOf([] { ParseSensorMode("mono"); }).find("--mode"), std::string::npos);
  EXPECT_NE(OptionsErrorOf([] { ParseDatasetKind("bag"); }).find("--dataset"), std::string::npos);
}

// ---------------------------------------------------------------- association

TEST(SequenceAssociation, GreedyOneToOneBySmallestDifference) {
  // 1.0 takes 1.005 (closer than 0.99); 2.0 has nothing within 0.02; 0.0 and 0.01 both want 0.005: the first wins.
  const auto m = detail::AssociateByTime({0.0, 0.01, 1.0, 2.0}, {0.005, 0.99, 1.005, 2.5}, 0.02);
  ASSERT_EQ(m.size(), 2u);
  EXPECT_EQ(m[0], std::make_pair(std::size_t{0}, std::size_t{0}));
  EXPECT_EQ(m[1], std::make_pair(std::size_t{2}, std::size_t{2}));
  EXPECT_TRUE(detail::AssociateByTime({0.0}, {0.02}, 0.02).empty());  // strictly within
}

TEST(SequenceAssociation, ReproducesTheAssociationFilesShippedWithTum) {
  // associations_full.txt (fr1_rpy) and ORB-SLAM2's fr3_office.txt were made by TUM's associate.py.
  for (const auto& [folder, file] : {std::pair{"slam/tum_fr1_rpy", "associations_full.txt"},
                                     std::pair{"slam/tum_fr3_long_office_household", "associations_orbslam2.txt"}}) {
    const fs::path dir = SharedData(folder);
    const auto rgb = detail::ReadStampedList(dir / "rgb.txt");
    const auto depth = detail::ReadStampedList(dir / "depth.txt");
    std::vector<double> a, b;
    for (const auto& e : rgb) a.push_back(e.timestamp);
    for (const auto& e : depth) b.push_back(e.timestamp);
    const auto matches = detail::AssociateByTime(a, b, 0.02);
    const auto expected = DataRows(dir / file);
    ASSERT_EQ(matches.size(), expected.size()) << folder;
    for (std::size_t k = 0; k < matches.size(); ++k) {
      ASSERT_EQ(rgb[matches[k].first].file, expected[k][1]) << folder << " pair " << k;
      ASSERT_EQ(depth[matches[k].second].file, expected[k][3]) << folder << " pair " << k;
    }
  }
}

// ---------------------------------------------------------------- TUM

TEST(TumSequence, Fr1RpyFromTheBlockAssociations) {
  SequenceOptions o = Tum(SharedData("slam/tum_fr1_rpy"));
  o.associations = "associations_block.txt";  // found in the dataset folder
  LogCapture log;
  auto seq = OpenSequence(o);
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, 120);
  EXPECT_EQ(info.missing_frames, 0);
  EXPECT_TRUE(log.Warnings().empty());
  EXPECT_EQ(info.kind, DatasetKind::kTum);
  EXPECT_EQ(info.mode, SensorMode::kRgbd);
  EXPECT_DOUBLE_EQ(info.camera.fx, 517.306408);
  EXPECT_DOUBLE_EQ(info.camera.fy, 516.469215);
  EXPECT_DOUBLE_EQ(info.camera.cx, 318.643040);
  EXPECT_DOUBLE_EQ(info.camera.cy, 255.313989);
  EXPECT_EQ(info.camera.width, 640);
  EXPECT_EQ(info.camera.height, 480);
  EXPECT_EQ(info.distortion, (std::vector<double>{0.262383, -0.953104, -0.005358, 0.002628, 1.163314}));
  ASSERT_TRUE(info.ground_truth.has_value());
  EXPECT_EQ(info.ground_truth->size(), 2742u);
  EXPECT_NE(info.description.find("120 frames"), std::string::npos) << info.description;

  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->index, 0);
  EXPECT_NEAR(f->timestamp, 1305031233.525708, 1e-6);
  EXPECT_EQ(f->name, "1305031233.525708.png");
  EXPECT_EQ(f->image.type(), CV_8UC3);
  EXPECT_EQ(f->image.size(), cv::Size(640, 480));
  ASSERT_EQ(f->depth.type(), CV_32FC1);
  EXPECT_EQ(f->depth.size(), f->image.size());
  EXPECT_TRUE(f->right.empty());
  EXPECT_TRUE(f->mask.empty());
  // Office depth: most pixels measured, between 0.3 and 8 m (raw / 5000).
  cv::Mat valid = f->depth > 0;
  EXPECT_GT(cv::countNonZero(valid), 640 * 480 / 2);
  double lo = 0, hi = 0;
  cv::minMaxLoc(f->depth, nullptr, &hi);
  cv::Mat positive;
  f->depth.copyTo(positive);
  positive.setTo(100, ~valid);
  cv::minMaxLoc(positive, &lo);
  EXPECT_GT(lo, 0.3);
  EXPECT_LT(hi, 8.0);
  // Every frame has a GT pose within 3.5 ms (meta.json).
  EXPECT_TRUE(PoseAt(*info.ground_truth, f->timestamp, 0.0035).has_value());
  const auto g = seq->Next();
  ASSERT_TRUE(g.has_value());
  EXPECT_EQ(g->index, 1);
  EXPECT_GT(g->timestamp, f->timestamp);
}

TEST(TumSequence, Fr1RpyAutomaticAssociationSkipsTheMissingWithOneWarning) {
  LogCapture log;
  auto seq = OpenSequence(Tum(SharedData("slam/tum_fr1_rpy")));
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, 120);
  EXPECT_EQ(info.missing_frames, 694 - 120);  // 694 associated pairs, 120 on disk
  const auto warnings = log.Warnings();
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("574"), std::string::npos) << warnings[0];
  // The same frames as the block's association file.
  const auto block = DataRows(SharedData("slam/tum_fr1_rpy/associations_block.txt"));
  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ("rgb/" + f->name, block[0][1]);
}

TEST(TumSequence, FirstAndMaxFramesCountAfterTheMissingOnes) {
  SequenceOptions o = Tum(SharedData("slam/tum_fr1_rpy"));
  o.first_frame = 10;
  o.max_frames = 5;
  auto seq = OpenSequence(o);
  EXPECT_EQ(seq->info().frame_count, 5);
  const auto block = DataRows(SharedData("slam/tum_fr1_rpy/associations_block.txt"));
  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(f->timestamp, std::stod(block[10][0]), 1e-6);
  int n = 1;
  while (seq->Next()) ++n;
  EXPECT_EQ(n, 5);
  o.first_frame = 120;
  o.max_frames = 0;
  EXPECT_NE(InputErrorOf([&] { OpenSequence(o); }).find("--first-frame"), std::string::npos);
}

TEST(TumSequence, Fr3OfficeWithFr3DefaultsAndGroundTruth) {
  SequenceOptions o = Tum(SharedData("slam/tum_fr3_long_office_household"));
  o.associations = o.path / "associations_orbslam2.txt";
  auto seq = OpenSequence(o);
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, 16);
  EXPECT_EQ(info.missing_frames, 2488 - 16);
  EXPECT_DOUBLE_EQ(info.camera.fx, 535.4);
  EXPECT_DOUBLE_EQ(info.camera.fy, 539.2);
  EXPECT_DOUBLE_EQ(info.camera.cx, 320.1);
  EXPECT_DOUBLE_EQ(info.camera.cy, 247.6);
  EXPECT_TRUE(info.distortion.empty());
  ASSERT_TRUE(info.ground_truth.has_value());
  EXPECT_EQ(info.ground_truth->size(), 8710u);
  EXPECT_NEAR(info.ground_truth->front().timestamp, 1341847980.79, 1e-6);
  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(f->timestamp, 1341847980.722988, 1e-6);
  // Explicit intrinsics win over the folder name.
  o.intrinsics = {500, 500, 320, 240};
  auto explicit_camera = OpenSequence(o);
  EXPECT_DOUBLE_EQ(explicit_camera->info().camera.fx, 500);
  EXPECT_EQ(explicit_camera->info().camera.width, 640);  // from the first frame
}

// A small TUM folder written here: 64x48 frames, 16-bit depth.
struct SmallTum {
  TempDir dir{"vitrine_seq_tum"};
  std::vector<double> times{100.0, 100.033, 100.066, 100.1};
  SmallTum() {
    fs::create_directories(dir / "rgb");
    fs::create_directories(dir / "depth");
    std::string rgb = "# timestamp filename\n", depth = "# timestamp filename\n";
    for (std::size_t i = 0; i < times.size(); ++i) {
      const std::string name = fmt::format("{:.6f}.png", times[i]);
      cv::Mat image(48, 64, CV_8UC3, cv::Scalar(10 * i, 50, 90));
      cv::Mat d(48, 64, CV_16UC1, cv::Scalar(5000 + 500 * i));
      cv::imwrite((dir / "rgb" / name).string(), image);
      cv::imwrite((dir / "depth" / name).string(), d);
      rgb += fmt::format("{:.6f} rgb/{}\n", times[i], name);
      depth += fmt::format("{:.6f} depth/{}\n", times[i] + 0.001, name);
    }
    Write("rgb.txt", rgb);
    Write("depth.txt", depth);
  }
  void Write(const std::string& name, const std::string& text) const { std::ofstream(dir / name) << text; }
  SequenceOptions Options() const {
    SequenceOptions o = Tum(dir.path());
    o.intrinsics = {60, 60, 32, 24};
    return o;
  }
};

TEST(TumSequence, SmallFolderReadsDepthInMetres) {
  SmallTum t;
  auto seq = OpenSequence(t.Options());
  EXPECT_EQ(seq->info().frame_count, 4);
  EXPECT_EQ(seq->info().camera.width, 64);
  EXPECT_EQ(seq->info().camera.height, 48);
  for (int i = 0; i < 4; ++i) {
    const auto f = seq->Next();
    ASSERT_TRUE(f.has_value());
    EXPECT_NEAR(f->timestamp, t.times[static_cast<std::size_t>(i)], 1e-9);
    EXPECT_FLOAT_EQ(f->depth.at<float>(10, 10), 1.0f + 0.1f * static_cast<float>(i));
  }
  EXPECT_FALSE(seq->Next().has_value());
  EXPECT_FALSE(seq->info().ground_truth.has_value());
}

TEST(TumSequence, TimestampsOutOfOrderNameTheFileAndLine) {
  SmallTum t;
  t.Write("rgb.txt", "# timestamp filename\n100.000000 rgb/100.000000.png\n100.066000 rgb/100.066000.png\n"
                     "100.033000 rgb/100.033000.png\n");
  const std::string e = InputErrorOf([&] { OpenSequence(t.Options()); });
  EXPECT_NE(e.find("rgb.txt"), std::string::npos) << e;
  EXPECT_NE(e.find("line 4"), std::string::npos) << e;
  EXPECT_NE(e.find("out of order"), std::string::npos) << e;
  t.Write("assoc.txt", "100.1 rgb/100.100000.png 100.1 depth/100.100000.png\n100.0 rgb/100.000000.png 100.0 depth/100.000000.png\n");
  SequenceOptions o = t.Options();
  o.associations = t.dir / "assoc.txt";
  const std::string a = InputErrorOf([&] { OpenSequence(o); });
  EXPECT_NE(a.find("assoc.txt"), std::string::npos) << a;
  EXPECT_NE(a.find("line 2"), std::string::npos) << a;
  t.Write("rgb.txt", "100.0\n");
  EXPECT_NE(InputErrorOf([&] { OpenSequence(t.Options()); }).find("line 1"), std::string::npos);
}

TEST(TumSequence, ListedButMissingImageIsSkippedAndCounted) {
  SmallTum t;
  fs::remove(t.dir / "rgb" / "100.066000.png");
  LogCapture log;
  auto seq = OpenSequence(t.Options());
  EXPECT_EQ(seq->info().frame_count, 3);
  EXPECT_EQ(seq->info().missing_frames, 1);
  ASSERT_EQ(log.Warnings().size(), 1u);
  EXPECT_NE(log.Warnings()[0].find("1 of 4"), std::string::npos) << log.Warnings()[0];
  std::vector<double> times;
  while (auto f = seq->Next()) times.push_back(f->timestamp);
  EXPECT_EQ(times, (std::vector<double>{100.0, 100.033, 100.1}));
}

TEST(TumSequence, CorruptPngIsAnInputErrorNamingIt) {
  SmallTum t;
  std::ofstream(t.dir / "rgb" / "100.033000.png") << "not a png at all";
  auto seq = OpenSequence(t.Options());
  ASSERT_TRUE(seq->Next().has_value());
  const std::string e = InputErrorOf([&] { seq->Next(); });
  EXPECT_NE(e.find("100.033000.png"), std::string::npos) << e;
  // A truncated PNG as well (decoders only warn).
  const std::string bytes = ReadFile(t.dir / "rgb" / "100.066000.png");
  std::ofstream(t.dir / "rgb" / "100.066000.png", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  EXPECT_NE(InputErrorOf([&] { seq->Next(); }).find("100.066000.png"), std::string::npos);
}

TEST(TumSequence, DepthOfTheWrongTypeIsAnInputError) {
  SmallTum t;
  cv::imwrite((t.dir / "depth" / "100.033000.png").string(), cv::Mat(48, 64, CV_8UC1, cv::Scalar(20)));
  cv::imwrite((t.dir / "depth" / "100.066000.png").string(), cv::Mat(48, 64, CV_16UC3, cv::Scalar(20, 20, 20)));
  auto seq = OpenSequence(t.Options());
  ASSERT_TRUE(seq->Next().has_value());
  for (const char* name : {"100.033000.png", "100.066000.png"}) {
    const std::string e = InputErrorOf([&] { seq->Next(); });
    EXPECT_NE(e.find(name), std::string::npos) << e;
    EXPECT_NE(e.find("depth of the wrong type"), std::string::npos) << e;
  }
}

TEST(TumSequence, WrongSizedImageAndUnknownCamera) {
  SmallTum t;
  cv::imwrite((t.dir / "rgb" / "100.066000.png").string(), cv::Mat(40, 64, CV_8UC3, cv::Scalar(1, 2, 3)));
  auto seq = OpenSequence(t.Options());
  seq->Next();
  seq->Next();
  EXPECT_NE(InputErrorOf([&] { seq->Next(); }).find("100.066000.png"), std::string::npos);
  // No --intrinsics, no --calib and a folder name that names no Freiburg camera.
  const std::string e = InputErrorOf([&] { OpenSequence(Tum(t.dir.path())); });
  EXPECT_NE(e.find("--intrinsics"), std::string::npos) << e;
}

TEST(TumSequence, CalibrationThatDoesNotFitTheImagesNamesTheCalibration) {
  SmallTum t;
  const fs::path wrong = t.dir / "wrong_calib.yaml";
  SaveStereoCalibration(wrong, StereoCalibration::Ideal({320, 240}, 300, 160, 120, 0.1));
  SequenceOptions o = Tum(t.dir.path());
  o.calibration = wrong;
  const std::string e = InputErrorOf([&] { OpenSequence(o); });
  EXPECT_EQ(e.rfind(wrong.string(), 0), 0u) << e;
  EXPECT_NE(e.find("320x240"), std::string::npos) << e;
  // A fitting one gives its left camera.
  const fs::path right = t.dir / "calib.yaml";
  SaveStereoCalibration(right, StereoCalibration::Ideal({64, 48}, 55, 31.5, 23.5, 0.1));
  o.calibration = right;
  auto seq = OpenSequence(o);
  EXPECT_DOUBLE_EQ(seq->info().camera.fx, 55);
  EXPECT_DOUBLE_EQ(seq->info().camera.cx, 31.5);
  EXPECT_TRUE(seq->info().distortion.empty());
}

// ---------------------------------------------------------------- KITTI

SequenceOptions Kitti(const fs::path& dir) {
  SequenceOptions o;
  o.kind = DatasetKind::kKitti;
  o.mode = SensorMode::kStereo;
  o.path = dir;
  return o;
}

TEST(KittiSequence, StereoExcerpt) {
  auto seq = OpenSequence(Kitti(SharedData("slam/kitti_stereo_excerpt")));
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, 51);
  EXPECT_EQ(info.mode, SensorMode::kStereo);
  EXPECT_NEAR(info.baseline, 0.5372, 1e-3);
  EXPECT_DOUBLE_EQ(info.camera.fx, 707.0912);
  EXPECT_DOUBLE_EQ(info.camera.cx, 601.8873);
  EXPECT_DOUBLE_EQ(info.camera.cy, 183.1104);
  EXPECT_EQ(info.camera.width, 1226);
  EXPECT_EQ(info.camera.height, 370);
  EXPECT_TRUE(info.kitti_times_implicit);
  EXPECT_TRUE(info.rectified_from_camera.isApprox(Eigen::Isometry3d::Identity()));
  ASSERT_TRUE(info.ground_truth.has_value());
  ASSERT_EQ(info.ground_truth->size(), 51u);
  EXPECT_DOUBLE_EQ((*info.ground_truth)[0].timestamp, 0.0);
  EXPECT_NEAR((*info.ground_truth)[10].timestamp, 1.0, 1e-12);
  // The car drives ~1.2 m along +z per frame.
  EXPECT_NEAR((*info.ground_truth)[1].world_from_camera.translation().z(), 1.198998, 1e-6);
  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_DOUBLE_EQ(f->timestamp, 0.0);
  EXPECT_EQ(f->name, "000000.png");
  EXPECT_EQ(f->image.type(), CV_8UC1);
  EXPECT_EQ(f->right.type(), CV_8UC1);
  EXPECT_EQ(f->image.size(), cv::Size(1226, 370));
  EXPECT_EQ(f->right.size(), f->image.size());
  EXPECT_TRUE(f->depth.empty());
  const auto g = seq->Next();
  ASSERT_TRUE(g.has_value());
  EXPECT_NEAR(g->timestamp, 0.1, 1e-12);
}

// A KITTI folder with a few of the excerpt's frames and a calib.txt of our own.
struct SmallKitti {
  TempDir dir{"vitrine_seq_kitti"};
  explicit SmallKitti(int frames = 3) {
    const fs::path src = SharedData("slam/kitti_stereo_excerpt");
    for (const char* cam : {"image_0", "image_1"}) {
      fs::create_directories(dir / cam);
      for (int i = 0; i < frames; ++i) {
        const std::string name = fmt::format("{:06d}.png", i);
        fs::copy_file(src / cam / name, dir / cam / name);
      }
    }
    // Unlabelled, as in the excerpt's source.
    const auto rows = DataRows(src / "calib.txt");
    std::string calib;
    for (const auto& row : rows) {
      for (std::size_t k = 1; k < row.size(); ++k) calib += row[k] + (k + 1 < row.size() ? " " : "\n");
    }
    Write("calib.txt", calib);
  }
  void Write(const std::string& name, const std::string& text) const { std::ofstream(dir / name) << text; }
};

TEST(KittiSequence, UnlabelledCalibTimesAndPosesFolder) {
  SmallKitti k;
  k.Write("times.txt", "0.000000e+00\n1.036000e-01\n2.072000e-01\n");
  fs::create_directories(k.dir / "poses");
  const auto poses = DataRows(SharedData("slam/kitti_stereo_excerpt/poses.txt"));
  std::string text;
  for (int i = 0; i < 3; ++i) {
    for (std::size_t c = 0; c < poses[static_cast<std::size_t>(i)].size(); ++c) text += poses[static_cast<std::size_t>(i)][c] + " ";
    text += "\n";
  }
  std::ofstream(k.dir / "poses" / "07.txt") << text;  // the only file
  auto seq = OpenSequence(Kitti(k.dir.path()));
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, 3);
  EXPECT_NEAR(info.baseline, 0.5372, 1e-3);
  EXPECT_FALSE(info.kitti_times_implicit);
  ASSERT_TRUE(info.ground_truth.has_value());
  ASSERT_EQ(info.ground_truth->size(), 3u);
  EXPECT_DOUBLE_EQ((*info.ground_truth)[1].timestamp, 0.1036);
  seq->Next();
  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_DOUBLE_EQ(f->timestamp, 0.1036);
  // More poses than times.txt lists frames.
  k.Write("times.txt", "0\n0.1\n");
  EXPECT_NE(InputErrorOf([&] { OpenSequence(Kitti(k.dir.path())); }).find("07.txt"), std::string::npos);
  // Times out of order.
  k.Write("times.txt", "0\n0.2\n0.1\n");
  const std::string e = InputErrorOf([&] { OpenSequence(Kitti(k.dir.path())); });
  EXPECT_NE(e.find("times.txt"), std::string::npos) << e;
  EXPECT_NE(e.find("line 3"), std::string::npos) << e;
}

TEST(KittiSequence, CalibWithoutP1AndMissingRightImages) {
  SmallKitti k;
  const auto rows = DataRows(SharedData("slam/kitti_stereo_excerpt/calib.txt"));
  std::string p0 = "P0:";
  for (std::size_t c = 1; c < rows[0].size(); ++c) p0 += " " + rows[0][c];
  k.Write("calib.txt", p0 + "\nP2: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  const std::string e = InputErrorOf([&] { OpenSequence(Kitti(k.dir.path())); });
  EXPECT_NE(e.find("calib.txt"), std::string::npos) << e;
  EXPECT_NE(e.find("P1"), std::string::npos) << e;
  fs::copy_file(SharedData("slam/kitti_stereo_excerpt/calib.txt"), k.dir / "calib.txt", fs::copy_options::overwrite_existing);
  fs::remove(k.dir / "image_1" / "000001.png");
  auto seq = OpenSequence(Kitti(k.dir.path()));
  EXPECT_EQ(seq->info().frame_count, 2);
  EXPECT_EQ(seq->info().missing_frames, 1);
  seq->Next();
  const auto f = seq->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_NEAR(f->timestamp, 0.2, 1e-12);  // frame 2 keeps its time
}

// ---------------------------------------------------------------- EuRoC

SequenceOptions Euroc(const fs::path& dir) {
  SequenceOptions o;
  o.kind = DatasetKind::kEuroc;
  o.mode = SensorMode::kStereo;
  o.path = dir;
  return o;
}

TEST(EurocSequence, MicroSetIsRectifiedWithGroundTruth) {
  auto seq = OpenSequence(Euroc(SharedData("slam/euroc_v1_01_easy_micro")));
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, 30);
  EXPECT_NEAR(info.baseline, 0.110078, 1e-4);
  EXPECT_EQ(info.camera.width, 752);
  EXPECT_EQ(info.camera.height, 480);
  EXPECT_GT(info.camera.fx, 400);
  EXPECT_LT(info.camera.fx, 470);
  EXPECT_DOUBLE_EQ(info.camera.fx, info.camera.fy);
  // R1 is a small rotation (the rig is nearly rectified already), but not the identity.
  const Eigen::AngleAxisd r1(info.rectified_from_camera.linear());
  EXPECT_GT(r1.angle(), 1e-4);
  EXPECT_LT(r1.angle(), 0.05);
  EXPECT_LT(info.rectified_from_camera.translation().norm(), 1e-12);
  ASSERT_TRUE(info.ground_truth.has_value());
  EXPECT_EQ(info.ground_truth->size(), 30u);
  EXPECT_NEAR(info.ground_truth->front().timestamp, 1403715274.312143104, 1e-6);
  EXPECT_NEAR(info.ground_truth->front().world_from_camera.translation().x(), 0.8687393558, 1e-9);

  // Rectified rows line up: matched ORB features have the same y and a positive disparity.
  std::vector<double> dy;
  int n = 0, negative = 0;
  double first_time = 0;
  while (auto f = seq->Next()) {
    if (n == 0) first_time = f->timestamp;
    EXPECT_EQ(f->image.size(), cv::Size(752, 480));
    EXPECT_EQ(f->right.size(), cv::Size(752, 480));
    EXPECT_EQ(f->image.type(), CV_8UC1);
    if (n == 0) {
      auto orb = cv::ORB::create(1500);
      std::vector<cv::KeyPoint> kl, kr;
      cv::Mat dl, dr;
      orb->detectAndCompute(f->image, {}, kl, dl);
      orb->detectAndCompute(f->right, {}, kr, dr);
      std::vector<cv::DMatch> matches;
      cv::BFMatcher(cv::NORM_HAMMING, true).match(dl, dr, matches);
      for (const auto& m : matches) {
        if (m.distance > 40) continue;
        const cv::Point2f a = kl[static_cast<std::size_t>(m.queryIdx)].pt, b = kr[static_cast<std::size_t>(m.trainIdx)].pt;
        if (std::abs(a.y - b.y) > 8) continue;  // a wrong match
        dy.push_back(std::abs(a.y - b.y));
        negative += a.x - b.x < -0.5;
      }
    }
    ++n;
  }
  EXPECT_EQ(n, 30);
  EXPECT_NEAR(first_time, 1403715274.312143104, 1e-6);
  ASSERT_GT(dy.size(), 100u);
  std::nth_element(dy.begin(), dy.begin() + static_cast<std::ptrdiff_t>(dy.size() / 2), dy.end());
  EXPECT_LT(dy[dy.size() / 2], 0.6);
  EXPECT_LT(negative, static_cast<int>(dy.size() / 10));  // 19 of 532 here, from wrong matches
}

TEST(EurocSequence, StateGroundTruthIsComposedWithCam0Extrinsics) {
  TempDir tmp("vitrine_seq_euroc");
  const fs::path src = SharedData("slam/euroc_v1_01_easy_micro/mav0");
  fs::create_directories(tmp / "V1" / "mav0" / "state_groundtruth_estimate0");
  for (const char* cam : {"cam0", "cam1"}) fs::create_directory_symlink(src / cam, tmp / "V1" / "mav0" / cam);
  // Body at the origin, then rotated 90 deg about z and moved to (1, 2, 3).
  std::ofstream(tmp / "V1" / "mav0" / "state_groundtruth_estimate0" / "data.csv")
      << "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v...\n"
      << "1403715274312143104,0,0,0,1,0,0,0,0,0,0\n"
      << "1403715274362142976,1,2,3," << std::sqrt(0.5) << ",0,0," << std::sqrt(0.5) << ",0,0,0\n";
  auto seq = OpenSequence(Euroc(tmp / "V1" / "mav0"));  // the mav0 folder itself works too
  ASSERT_TRUE(seq->info().ground_truth.has_value());
  const Trajectory& gt = *seq->info().ground_truth;
  ASSERT_EQ(gt.size(), 2u);
  EXPECT_NEAR(gt[0].timestamp, 1403715274.312143104, 1e-6);
  // T_BS of cam0 (sensor.yaml): translation (-0.0216401454975, -0.064676986768, 0.00981073058949), first row of R.
  EXPECT_NEAR(gt[0].world_from_camera.translation().x(), -0.0216401454975, 1e-9);
  EXPECT_NEAR(gt[0].world_from_camera.translation().y(), -0.064676986768, 1e-9);
  EXPECT_NEAR(gt[0].world_from_camera.translation().z(), 0.00981073058949, 1e-9);
  EXPECT_NEAR(gt[0].world_from_camera.linear()(0, 1), -0.999880929698, 1e-6);
  // Rz(90): (x, y, z) -> (-y, x, z), then + (1, 2, 3).
  EXPECT_NEAR(gt[1].world_from_camera.translation().x(), 1 + 0.064676986768, 1e-9);
  EXPECT_NEAR(gt[1].world_from_camera.translation().y(), 2 - 0.0216401454975, 1e-9);
  EXPECT_NEAR(gt[1].world_from_camera.translation().z(), 3 + 0.00981073058949, 1e-9);
  EXPECT_EQ(seq->info().frame_count, 30);
}

TEST(EurocSequence, BrokenImageListAndSensorFile) {
  TempDir tmp("vitrine_seq_euroc");
  const fs::path src = SharedData("slam/euroc_v1_01_easy_micro/mav0");
  for (const char* cam : {"cam0", "cam1"}) {
    fs::create_directories(tmp / "mav0" / cam);
    fs::create_directory_symlink(src / cam / "data", tmp / "mav0" / cam / "data");
    fs::copy_file(src / cam / "sensor.yaml", tmp / "mav0" / cam / "sensor.yaml");
    fs::copy_file(src / cam / "data.csv", tmp / "mav0" / cam / "data.csv");
  }
  std::ofstream(tmp / "mav0" / "cam1" / "data.csv") << "#timestamp [ns],filename\n1403715274362142976,1403715274362142976.png\n"
                                                     << "1403715274312143104,1403715274312143104.png\n";
  std::string e = InputErrorOf([&] { OpenSequence(Euroc(tmp.path())); });
  EXPECT_NE(e.find("cam1/data.csv"), std::string::npos) << e;
  EXPECT_NE(e.find("line 3"), std::string::npos) << e;
  fs::copy_file(src / "cam1" / "data.csv", tmp / "mav0" / "cam1" / "data.csv", fs::copy_options::overwrite_existing);
  std::string yaml = ReadFile(src / "cam1" / "sensor.yaml");
  yaml.replace(yaml.find("resolution: [752, 480]"), 22, "resolution: [640, 480]");
  std::ofstream(tmp / "mav0" / "cam1" / "sensor.yaml") << yaml;
  e = InputErrorOf([&] { OpenSequence(Euroc(tmp.path())); });
  EXPECT_NE(e.find("cam1/sensor.yaml"), std::string::npos) << e;
  yaml.replace(yaml.find("resolution: [640, 480]"), 22, "resolution: [752, 480]");
  yaml.replace(yaml.find("radial-tangential"), 17, "equidistant");
  std::ofstream(tmp / "mav0" / "cam1" / "sensor.yaml") << yaml;
  e = InputErrorOf([&] { OpenSequence(Euroc(tmp.path())); });
  EXPECT_NE(e.find("equidistant"), std::string::npos) << e;
}

// ---------------------------------------------------------------- synth

struct SynthFixture {
  TempDir dir{"vitrine_seq_synth"};
  synth::SequenceSummary summary;
  SynthFixture() {
    synth::SequenceOptions o;
    o.frames = 4;
    o.width = 96;
    o.height = 72;
    o.focal = 80;
    o.stereo = true;
    o.person = true;
    o.baseline = 0.12;
    synth::SceneOptions so;
    so.seed = 5;
    summary = synth::WriteSequence(dir.path(), synth::MakeScene(so), o);
  }
  SequenceOptions Options(SensorMode mode) const {
    SequenceOptions o;
    o.kind = DatasetKind::kSynth;
    o.mode = mode;
    o.path = dir.path();
    return o;
  }
};

TEST(SynthSequenceInput, RgbdAndStereoFromOneGeneratedSequence) {
  SynthFixture s;
  // Paint a "person" into frame 1's mask: InputFrame::mask must be 0 there and 255 elsewhere.
  const auto masks = DataRows(s.dir / "mask.txt");
  cv::Mat painted(72, 96, CV_8UC1, cv::Scalar(0));
  painted(cv::Rect(10, 20, 30, 15)).setTo(255);
  cv::imwrite((s.dir / masks[1][1]).string(), painted);

  auto rgbd = OpenSequence(s.Options(SensorMode::kRgbd));
  const SequenceInfo& info = rgbd->info();
  EXPECT_EQ(info.frame_count, 4);
  EXPECT_EQ(info.kind, DatasetKind::kSynth);
  EXPECT_DOUBLE_EQ(info.camera.fx, 80);
  EXPECT_EQ(info.camera.width, 96);
  EXPECT_TRUE(info.distortion.empty());
  ASSERT_TRUE(info.ground_truth.has_value());
  EXPECT_EQ(info.ground_truth->size(), 4u);
  int index = 0;
  while (auto f = rgbd->Next()) {
    EXPECT_NEAR(f->timestamp, (*info.ground_truth)[static_cast<std::size_t>(index)].timestamp, 1e-9);
    EXPECT_EQ(f->image.type(), CV_8UC3);
    ASSERT_EQ(f->depth.type(), CV_32FC1);
    EXPECT_TRUE(f->right.empty());
    // Depth equals the PNG / 5000.
    const cv::Mat raw = ReadImage(s.dir / "depth" / (f->name), -1);
    EXPECT_FLOAT_EQ(f->depth.at<float>(30, 40), static_cast<float>(raw.at<std::uint16_t>(30, 40) / 5000.0));
    ASSERT_EQ(f->mask.type(), CV_8UC1);
    const cv::Mat file_mask = ReadImage(s.dir / masks[static_cast<std::size_t>(index)][1], -1);
    cv::Mat expected = file_mask == 0;
    EXPECT_EQ(cv::countNonZero(f->mask != expected), 0) << "frame " << index;
    if (index == 1) {
      EXPECT_EQ(f->mask.at<std::uint8_t>(25, 20), 0);
      EXPECT_EQ(f->mask.at<std::uint8_t>(60, 80), 255);
    }
    ++index;
  }
  EXPECT_EQ(index, 4);

  auto stereo = OpenSequence(s.Options(SensorMode::kStereo));
  EXPECT_EQ(stereo->info().frame_count, 4);
  EXPECT_DOUBLE_EQ(stereo->info().baseline, 0.12);
  const auto f = stereo->Next();
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->right.size(), f->image.size());
  EXPECT_EQ(f->right.type(), CV_8UC3);
  EXPECT_TRUE(f->depth.empty());
  EXPECT_FALSE(f->mask.empty());

  // Without right/ the stereo mode is refused, naming right.txt.
  fs::remove_all(s.dir / "right");
  fs::remove(s.dir / "right.txt");
  const std::string e = InputErrorOf([&] { OpenSequence(s.Options(SensorMode::kStereo)); });
  EXPECT_NE(e.find("right.txt"), std::string::npos) << e;
  EXPECT_NE(e.find("--stereo"), std::string::npos) << e;
}

// ---------------------------------------------------------------- composite video

TEST(CompositeSequence, SideBySideVideoIsSplitAndRectified) {
  TempDir tmp("vitrine_seq_composite");
  const fs::path video = tmp / "rig.avi";
  const cv::Size view(160, 120);
  cv::VideoWriter writer(video.string(), cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 10.0, {2 * view.width, view.height});
  if (!writer.isOpened()) GTEST_SKIP() << "OpenCV has no MJPG/AVI writer here";
  cv::Mat texture(view, CV_8UC3);
  cv::randu(texture, 0, 255);
  for (int i = 0; i < 6; ++i) {
    cv::Mat frame(view.height, 2 * view.width, CV_8UC3);
    texture.copyTo(frame(cv::Rect(0, 0, view.width, view.height)));
    cv::Mat shifted;
    cv::flip(texture, shifted, 1);
    shifted.copyTo(frame(cv::Rect(view.width, 0, view.width, view.height)));
    frame.col(i).setTo(cv::Scalar(255, 255, 255));
    writer.write(frame);
  }
  writer.release();
  const fs::path calib = tmp / "rig.yaml";
  SaveStereoCalibration(calib, StereoCalibration::Ideal(view, 150, 79.5, 59.5, 0.06));
  SequenceOptions o;
  o.kind = DatasetKind::kComposite;
  o.mode = SensorMode::kStereo;
  o.path = video;
  o.calibration = calib;
  o.first_frame = 1;
  auto seq = OpenSequence(o);
  const SequenceInfo& info = seq->info();
  EXPECT_EQ(info.frame_count, -1);
  EXPECT_NEAR(info.baseline, 0.06, 1e-9);
  EXPECT_NEAR(info.camera.fx, 150, 1e-6);
  EXPECT_EQ(info.camera.width, 160);
  EXPECT_EQ(info.camera.height, 120);
  EXPECT_FALSE(info.ground_truth.has_value());
  std::vector<double> times;
  while (auto f = seq->Next()) {
    EXPECT_EQ(f->index, static_cast<int>(times.size()));
    EXPECT_EQ(f->image.size(), view);
    EXPECT_EQ(f->right.size(), view);
    EXPECT_EQ(f->image.type(), CV_8UC3);
    times.push_back(f->timestamp);
  }
  ASSERT_EQ(times.size(), 5u);  // 6 frames, the first skipped
  for (std::size_t i = 0; i < times.size(); ++i) EXPECT_NEAR(times[i], (i + 1) / 10.0, 1e-3);

  // A calibration for other views names the calibration.
  const fs::path wrong = tmp / "wrong.yaml";
  SaveStereoCalibration(wrong, StereoCalibration::Ideal({320, 240}, 300, 159.5, 119.5, 0.06));
  o.calibration = wrong;
  const std::string e = InputErrorOf([&] { OpenSequence(o); });
  EXPECT_EQ(e.rfind(wrong.string(), 0), 0u) << e;
  o.calibration = tmp / "missing.yaml";
  EXPECT_NE(InputErrorOf([&] { OpenSequence(o); }).find("missing.yaml"), std::string::npos);
}

}  // namespace
}  // namespace vitrine::slam
