#include "vitrine/core/video_source.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine {
namespace {

TEST(VideoSource, ImageFilesGiveBgrFramesWithIndexTimes) {
  testing::TempDir tmp("vitrine_video_source");
  std::vector<fs::path> files;
  for (int i = 0; i < 5; ++i) {
    files.push_back(tmp / fmt::format("f{}.png", i));
    cv::imwrite(files.back().string(), cv::Mat(12, 16, CV_8UC1, cv::Scalar(40 * i)));  // grey on disk
  }
  VideoSourceOptions o;
  o.fps = 4;
  o.stride = 2;
  auto source = OpenImageFiles(files, o);
  EXPECT_EQ(source->Describe(), "5 image(s)");
  std::vector<int> indices;
  while (auto f = source->Next()) {
    EXPECT_EQ(f->image.type(), CV_8UC3);
    EXPECT_EQ(f->image.at<cv::Vec3b>(3, 3)[1], 40 * f->index);
    EXPECT_DOUBLE_EQ(f->time_s, f->index / 4.0);
    EXPECT_EQ(f->name, fmt::format("f{}.png", f->index));
    indices.push_back(f->index);
  }
  EXPECT_EQ(indices, (std::vector<int>{0, 2, 4}));
  o.max_frames = 2;
  o.stride = 1;
  auto limited = OpenImageFiles(files, o);
  int n = 0;
  while (limited->Next()) ++n;
  EXPECT_EQ(n, 2);
  // A broken file is an InputError naming it, when it is reached.
  std::ofstream(tmp / "broken.png") << "no image";
  auto broken = OpenImageFiles({tmp / "broken.png"});
  try {
    broken->Next();
    ADD_FAILURE() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("broken.png"), std::string::npos);
  }
  EXPECT_THROW(OpenImageFiles({}), InputError);
  EXPECT_THROW(OpenVideoFile(tmp / "missing.mp4"), InputError);
}

TEST(VideoSource, OptionsAndCameraSpecs) {
  VideoSourceOptions o;
  EXPECT_NO_THROW(o.Check());
  o.stride = 0;
  EXPECT_THROW(o.Check(), OptionsError);
  o = {};
  o.fps = -1;
  EXPECT_THROW(o.Check(), OptionsError);
  o = {};
  o.max_frames = -3;
  EXPECT_THROW(o.Check(), OptionsError);
  EXPECT_EQ(CameraIndexFromSpec("camera"), 0);
  EXPECT_EQ(CameraIndexFromSpec("camera:2"), 2);
  EXPECT_EQ(CameraIndexFromSpec("clip.mp4"), std::nullopt);
  EXPECT_EQ(CameraIndexFromSpec("cameras.mp4"), std::nullopt);
  EXPECT_THROW(CameraIndexFromSpec("camera:x"), InputError);
  EXPECT_THROW(CameraIndexFromSpec("camera:-1"), InputError);
  EXPECT_THROW(CameraIndexFromSpec("camera:"), InputError);
}

}  // namespace
}  // namespace vitrine
