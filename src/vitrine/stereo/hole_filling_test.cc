#include "vitrine/stereo/hole_filling.h"

#include <gtest/gtest.h>

#include <limits>

#include "vitrine/core/error.h"

namespace vitrine::stereo {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

cv::Mat1f Row(std::initializer_list<float> values) {
  cv::Mat1f m(1, static_cast<int>(values.size()));
  int i = 0;
  for (float v : values) m(0, i++) = v;
  return m;
}

TEST(HoleFilling, SimilarSidesGetTheMean) {
  cv::Mat1f d = Row({10, kInf, kInf, kInf, 12, 12});
  HoleFillOptions o;
  o.discontinuity_threshold = 3;
  EXPECT_EQ(FillHolesAlongRows(d, o), 3);
  for (int u = 1; u <= 3; ++u) EXPECT_FLOAT_EQ(d(0, u), 11.f);
}

TEST(HoleFilling, DiscontinuityTakesTheFarSide) {
  cv::Mat1f d = Row({30, kInf, kInf, 8, kInf, 40});
  HoleFillOptions o;
  o.discontinuity_threshold = 3;
  FillHolesAlongRows(d, o);
  EXPECT_FLOAT_EQ(d(0, 1), 8.f);  // min(30, 8): background
  EXPECT_FLOAT_EQ(d(0, 2), 8.f);
  EXPECT_FLOAT_EQ(d(0, 4), 8.f);  // min(8, 40)
}

TEST(HoleFilling, ThresholdIsStrict) {
  cv::Mat1f d = Row({10, kInf, 13});
  HoleFillOptions o;
  o.discontinuity_threshold = 3;  // |10 - 13| = 3 is not < 3 -> min
  FillHolesAlongRows(d, o);
  EXPECT_FLOAT_EQ(d(0, 1), 10.f);
}

TEST(HoleFilling, LongRunsStayInvalidWithALimit) {
  cv::Mat1f d = Row({5, kInf, kInf, kInf, kInf, 5, kInf, 5});
  HoleFillOptions o;
  o.max_run = 3;
  EXPECT_EQ(FillHolesAlongRows(d, o), 1);
  for (int u = 1; u <= 4; ++u) EXPECT_FALSE(std::isfinite(d(0, u)));
  EXPECT_FLOAT_EQ(d(0, 6), 5.f);
}

TEST(HoleFilling, BordersOnlyWhenAsked) {
  cv::Mat1f d = Row({kInf, kInf, 7, 9, kInf});
  HoleFillOptions o;
  FillHolesAlongRows(d, o);
  EXPECT_FALSE(std::isfinite(d(0, 0)));
  EXPECT_FALSE(std::isfinite(d(0, 4)));
  o.fill_borders = true;
  FillHolesAlongRows(d, o);
  EXPECT_FLOAT_EQ(d(0, 0), 7.f);
  EXPECT_FLOAT_EQ(d(0, 1), 7.f);
  EXPECT_FLOAT_EQ(d(0, 4), 9.f);
}

TEST(HoleFilling, ColumnsFollowTheSameRule) {
  cv::Mat1f d(5, 1);
  d(0, 0) = 20, d(1, 0) = kInf, d(2, 0) = kInf, d(3, 0) = 4, d(4, 0) = 4;
  HoleFillOptions o;
  FillHolesAlongColumns(d, o);
  EXPECT_FLOAT_EQ(d(1, 0), 4.f);
  EXPECT_FLOAT_EQ(d(2, 0), 4.f);
}

TEST(HoleFilling, AllInvalidRowStaysInvalid) {
  cv::Mat1f d = Row({kInf, kInf, kInf});
  HoleFillOptions o;
  o.fill_borders = true;
  EXPECT_EQ(FillHolesAlongRows(d, o), 0);
}

TEST(HoleFilling, RejectsBadOptions) {
  cv::Mat1f d = Row({1, 2});
  HoleFillOptions o;
  o.max_run = -1;
  EXPECT_THROW(FillHolesAlongRows(d, o), OptionsError);
}

}  // namespace
}  // namespace vitrine::stereo
