#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <opencv2/imgcodecs.hpp>

#include "vitrine/core/error.h"
#include "vitrine/core/file_util.h"
#include "vitrine/core/image_io.h"
#include "vitrine/testing/test_utils.h"

namespace vitrine {
namespace {

TEST(Pfm, RoundTripKeepsValuesAndInf) {
  testing::TempDir dir;
  cv::Mat d(7, 5, CV_32F);
  cv::randu(d, -3, 90);
  d.at<float>(2, 3) = std::numeric_limits<float>::infinity();
  WritePfm(dir / "d.pfm", d);
  cv::Mat back = ReadPfm(dir / "d.pfm");
  ASSERT_EQ(back.size(), d.size());
  for (int r = 0; r < d.rows; ++r)
    for (int c = 0; c < d.cols; ++c) EXPECT_EQ(std::memcmp(&back.at<float>(r, c), &d.at<float>(r, c), 4), 0);
}

TEST(Pfm, RowsAreStoredBottomToTop) {
  testing::TempDir dir;
  cv::Mat d = (cv::Mat_<float>(2, 1) << 1.0f, 2.0f);  // top row 1, bottom row 2
  WritePfm(dir / "d.pfm", d);
  const std::string bytes = ReadFile(dir / "d.pfm");
  float first;
  std::memcpy(&first, bytes.data() + bytes.size() - 8, 4);
  EXPECT_EQ(first, 2.0f);  // the bottom row comes first in the file
}

TEST(Pfm, TruncatedFileIsAnInputErrorNamingTheFile) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "bad.pfm", "Pf\n10 10\n-1\n\x01\x02");
  try {
    ReadPfm(dir / "bad.pfm");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("bad.pfm"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos);
  }
}

TEST(Disparity, PngUsesKittiScaleAndZeroForInvalid) {
  testing::TempDir dir;
  cv::Mat d = (cv::Mat_<float>(1, 3) << 1.5f, std::numeric_limits<float>::infinity(), 100.25f);
  WriteDisparity(dir / "d.png", d);
  cv::Mat raw = cv::imread((dir / "d.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(raw.type(), CV_16UC1);
  EXPECT_EQ(raw.at<uint16_t>(0), 384);
  EXPECT_EQ(raw.at<uint16_t>(1), 0);
  cv::Mat back = ReadDisparity(dir / "d.png");
  EXPECT_FLOAT_EQ(back.at<float>(0), 1.5f);
  EXPECT_TRUE(std::isinf(back.at<float>(1)));
  EXPECT_FLOAT_EQ(back.at<float>(2), 100.25f);
}

TEST(Depth, TumScaleRoundTrip) {
  testing::TempDir dir;
  cv::Mat z = (cv::Mat_<float>(1, 3) << 1.0f, 0.0f, 2.5002f);
  WriteDepthPng(dir / "z.png", z);
  cv::Mat back = ReadDepthPng(dir / "z.png");
  EXPECT_NEAR(back.at<float>(0), 1.0f, 1e-6);
  EXPECT_EQ(back.at<float>(1), 0.0f);
  EXPECT_NEAR(back.at<float>(2), 2.5002f, 1e-4);
}

TEST(ReadImage, CorruptAndMissingFilesNameTheFile) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "corrupt.png", "\x89PNG garbage");
  EXPECT_THROW(ReadImage(dir / "corrupt.png"), InputError);
  EXPECT_THROW(ReadImage(dir / "missing.png"), InputError);
  try {
    ReadImage(dir / "missing.png");
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("missing.png"), std::string::npos);
  }
}

TEST(WriteAtomically, FailureLeavesPreviousContent) {
  testing::TempDir dir;
  WriteFileAtomically(dir / "keep.txt", "old");
  EXPECT_THROW(WriteAtomically(dir / "keep.txt", [](const fs::path& tmp) {
                 std::ofstream(tmp) << "half";
                 throw Error("writer failed midway");
               }),
               Error);
  EXPECT_EQ(ReadFile(dir / "keep.txt"), "old");
  int files = 0;
  for (auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1) << "temporary file left behind";
}

TEST(FileList, NaturalOrderAndNoMatchError) {
  testing::TempDir dir;
  for (const char* n : {"img10.png", "img2.png", "img1.png"}) WriteFileAtomically(dir / n, "x");
  auto files = ExpandFileList({(dir / "img*.png").string()});
  ASSERT_EQ(files.size(), 3u);
  EXPECT_EQ(files[0].filename(), "img1.png");
  EXPECT_EQ(files[1].filename(), "img2.png");
  EXPECT_EQ(files[2].filename(), "img10.png");
  EXPECT_THROW(ExpandFileList({(dir / "none*.jpg").string()}), InputError);
  EXPECT_TRUE(NaturalLess("a2", "a10"));
  EXPECT_FALSE(NaturalLess("a10", "a2"));
  EXPECT_TRUE(NaturalLess("a", "ab"));
}

}  // namespace
}  // namespace vitrine
