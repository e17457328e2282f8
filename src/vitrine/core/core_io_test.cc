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

// A header that ends the file (no byte after the scale) used to make the data start at offset 0,
// so a 1x1 map was read from the header's own bytes.
TEST(Pfm, HeaderWithoutDataIsTruncated) {
  try {
    ParsePfm("Pf\n1 1\n-1", "short.pfm");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.input(), "short.pfm");
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos);
  }
}

TEST(Pfm, ParsesFromMemoryLikeTheFile) {
  const std::string one = "Pf\n1 1\n-1\n" + std::string("\x00\x00\x80\x3f", 4);  // 1.0f, little-endian
  const cv::Mat m = ParsePfm(one, "mem.pfm");
  ASSERT_EQ(m.type(), CV_32FC1);
  EXPECT_EQ(m.at<float>(0, 0), 1.0f);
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

std::string Encode(const std::string& ext, const cv::Mat& image, const std::vector<int>& params = {}) {
  std::vector<uchar> buf;
  EXPECT_TRUE(cv::imencode(ext, image, buf, params));
  return std::string(buf.begin(), buf.end());
}

cv::Mat Noise(int w, int h) {
  cv::Mat m(h, w, CV_8UC3);
  cv::randu(m, 0, 255);
  return m;
}

std::string ErrorOf(const fs::path& path) {
  try {
    ReadImage(path);
  } catch (const InputError& e) {
    return e.what();
  }
  return "(accepted)";
}

TEST(ReadImage, TruncatedJpegIsAnInputErrorNamingTheFile) {
  testing::TempDir dir;
  for (const int progressive : {0, 1}) {
    const std::string jpeg = Encode(".jpg", Noise(96, 64), {cv::IMWRITE_JPEG_PROGRESSIVE, progressive});
    WriteFileAtomically(dir / "whole.jpg", jpeg);
    EXPECT_EQ(ReadImage(dir / "whole.jpg").size(), cv::Size(96, 64));
    // Bytes after the end-of-image marker (some cameras append data) are fine.
    WriteFileAtomically(dir / "trailer.jpg", jpeg + "trailing data");
    EXPECT_EQ(ReadImage(dir / "trailer.jpg").size(), cv::Size(96, 64));
    // libjpeg decodes a cut file with a warning only (the rest grey).
    for (const double keep : {0.9, 0.5, 0.02}) {
      WriteFileAtomically(dir / "cut.jpg", jpeg.substr(0, static_cast<std::size_t>(keep * jpeg.size())));
      const std::string e = ErrorOf(dir / "cut.jpg");
      EXPECT_NE(e.find("cut.jpg"), std::string::npos) << e;
      EXPECT_NE(e.find("truncated"), std::string::npos) << e;
    }
  }
}

TEST(ReadImage, TruncatedPngEmptyFileAndHugeSizesAreRefused) {
  testing::TempDir dir;
  const std::string png = Encode(".png", Noise(40, 30));
  WriteFileAtomically(dir / "cut.png", png.substr(0, png.size() - 12));  // without IEND
  EXPECT_NE(ErrorOf(dir / "cut.png").find("truncated PNG"), std::string::npos) << ErrorOf(dir / "cut.png");
  WriteFileAtomically(dir / "empty.png", "");
  EXPECT_NE(ErrorOf(dir / "empty.png").find("empty.png: empty file"), std::string::npos) << ErrorOf(dir / "empty.png");
  // An IHDR of 100000 x 100000 (a few bytes on disk) is refused before anything is decoded.
  std::string huge = png.substr(0, 16);
  for (const std::uint32_t side : {100000u, 100000u})
    for (int shift : {24, 16, 8, 0}) huge += static_cast<char>((side >> shift) & 0xFF);
  huge += png.substr(24);
  WriteFileAtomically(dir / "huge.png", huge);
  EXPECT_NE(ErrorOf(dir / "huge.png").find("beyond the limit"), std::string::npos) << ErrorOf(dir / "huge.png");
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
