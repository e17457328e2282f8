#include "vitrine/survey/reliability.h"

#include <gtest/gtest.h>

#include <cmath>

#include "vitrine/survey/questionnaire.h"
#include "vitrine/survey/simulate.h"

namespace vitrine::survey {
namespace {

// Hand-worked example, 5 respondents x 3 items:
//        x1 x2 x3 | sum
//   R1    1  2  1 |  4
//   R2    2  2  3 |  7
//   R3    3  4  3 | 10
//   R4    4  4  5 | 13
//   R5    5  3  3 | 11
// Means 3, 3, 3 (sum 9). Deviations x1: -2 -1 0 1 2; x2: -1 -1 1 1 0; x3: -2 0 0 2 0.
// Variances (n-1 = 4): x1 10/4 = 2.5, x2 4/4 = 1.0, x3 8/4 = 2.0; sum deviations -5 -2 1 4 2 -> 50/4 = 12.5.
// alpha = 3/2 * (1 - (2.5 + 1 + 2) / 12.5) = 1.5 * 0.56 = 0.84.
// Covariances: c12 = (2+1+0+1+0)/4 = 1.0, c13 = (4+0+0+2+0)/4 = 1.5, c23 = (2+0+0+2+0)/4 = 1.0
//   (check: 5.5 + 2 * 3.5 = 12.5 = var of sums).
// Correlations: r12 = 1/sqrt(2.5) = 0.632456, r13 = 1.5/sqrt(5) = 0.670820, r23 = 1/sqrt(2) = 0.707107;
//   mean r = 0.670128; standardised alpha = 3 r / (1 + 2 r) = 0.859044.
// CITC: x1 vs x2+x3: cov 2.5, var(x2+x3) = 1 + 2 + 2 = 5 -> 2.5 / sqrt(2.5 * 5) = 0.707107
//       x2 vs x1+x3: cov 2.0, var = 2.5 + 2 + 3 = 7.5 -> 2 / sqrt(7.5) = 0.730297
//       x3 vs x1+x2: cov 2.5, var = 2.5 + 1 + 2 = 5.5 -> 2.5 / sqrt(11) = 0.753778
// Alpha if deleted: without x1: 2 (1 - 3/5) = 0.8; without x2: 2 (1 - 4.5/7.5) = 0.8;
//                   without x3: 2 (1 - 3.5/5.5) = 0.727273.
// Feldt 95% CI, df (4, 8): F.975(4,8) = 5.0526, F.025(4,8) = 1/F.975(8,4) = 1/8.9796:
//   [1 - 0.16 * 5.0526, 1 - 0.16 / 8.9796] = [0.1916, 0.9822].
const ScoreRows kHand = {{1, 2, 1}, {2, 2, 3}, {3, 4, 3}, {4, 4, 5}, {5, 3, 3}};

TEST(Reliability, HandWorkedExample) {
  const SymMatrix cov = Covariance(kHand);
  EXPECT_DOUBLE_EQ(cov(0, 0), 2.5);
  EXPECT_DOUBLE_EQ(cov(1, 1), 1.0);
  EXPECT_DOUBLE_EQ(cov(2, 2), 2.0);
  EXPECT_DOUBLE_EQ(cov(0, 1), 1.0);
  EXPECT_DOUBLE_EQ(cov(0, 2), 1.5);
  EXPECT_DOUBLE_EQ(cov(2, 1), 1.0);
  const ReliabilityResult r = AnalyzeReliability(cov, 5, {"x1", "x2", "x3"});
  EXPECT_NEAR(r.alpha, 0.84, 1e-12);
  EXPECT_NEAR(CronbachAlphaFromSums(kHand), 0.84, 1e-12);
  EXPECT_NEAR(r.mean_inter_item_correlation, 0.670128, 1e-6);
  EXPECT_NEAR(r.standardized_alpha, 0.859044, 1e-6);
  EXPECT_EQ(r.verdict, Verdict::kHigh);
  ASSERT_EQ(r.citc.size(), 3u);
  EXPECT_NEAR(r.citc[0], 0.707107, 1e-6);
  EXPECT_NEAR(r.citc[1], 0.730297, 1e-6);
  EXPECT_NEAR(r.citc[2], 0.753778, 1e-6);
  EXPECT_NEAR(r.alpha_if_deleted[0], 0.8, 1e-12);
  EXPECT_NEAR(r.alpha_if_deleted[1], 0.8, 1e-12);
  EXPECT_NEAR(r.alpha_if_deleted[2], 0.727273, 1e-6);
  EXPECT_NEAR(r.alpha_ci_low, 0.1916, 1e-3);
  EXPECT_NEAR(r.alpha_ci_high, 0.9822, 1e-3);
  EXPECT_TRUE(r.notes.empty()) << r.notes[0];
}

// 2 items, 4 respondents: x1 = 1 2 3 4, x2 = 2 1 4 3. Variances 5/3 each, covariance
// (0.75 * 4)/3 = 1; alpha = 2 (1 - (10/3) / (10/3 + 2)) = 0.75; r = 1 / (5/3) = 0.6 and, with
// equal variances, standardised alpha = 2 r / (1 + r) = 0.75 too. CITC = r = 0.6; alpha if
// deleted is undefined (one item would remain).
TEST(Reliability, TwoItems) {
  const ScoreRows rows = {{1, 2}, {2, 1}, {3, 4}, {4, 3}};
  const ReliabilityResult r = AnalyzeReliability(Covariance(rows), 4, {"a", "b"});
  EXPECT_NEAR(r.alpha, 0.75, 1e-12);
  EXPECT_NEAR(r.standardized_alpha, 0.75, 1e-12);
  EXPECT_NEAR(r.citc[0], 0.6, 1e-12);
  EXPECT_NEAR(r.citc[1], 0.6, 1e-12);
  EXPECT_TRUE(std::isnan(r.alpha_if_deleted[0]));
  EXPECT_TRUE(std::isnan(r.alpha_if_deleted[1]));
  EXPECT_EQ(r.verdict, Verdict::kGood);
  EXPECT_NEAR(CronbachAlphaFromSums(rows), 0.75, 1e-12);
}

// Zero-variance item: x1 = 1 2 3 4 5, x2 = 3 3 3 3 3, x3 = 1 3 3 5 3. Variances 2.5, 0, 2;
// c13 = 1.5, total = 4.5 + 3 = 7.5 -> alpha = 1.5 (1 - 4.5/7.5) = 0.6 (acceptable).
// x2's correlations (and so the standardised alpha and its CITC) are undefined; deleting it
// gives 2 (1 - 4.5/7.5) = 0.8.
TEST(Reliability, ZeroVarianceItem) {
  const ScoreRows rows = {{1, 3, 1}, {2, 3, 3}, {3, 3, 3}, {4, 3, 5}, {5, 3, 3}};
  const ReliabilityResult r = AnalyzeReliability(Covariance(rows), 5, {"x1", "x2", "x3"});
  EXPECT_NEAR(r.alpha, 0.6, 1e-12);
  EXPECT_EQ(r.verdict, Verdict::kAcceptable);
  EXPECT_TRUE(std::isnan(r.standardized_alpha));
  EXPECT_TRUE(std::isnan(r.citc[1]));
  EXPECT_FALSE(std::isnan(r.citc[0]));
  EXPECT_NEAR(r.alpha_if_deleted[1], 0.8, 1e-12);
  bool mentioned = false;
  for (const auto& n : r.notes) mentioned |= n.find("zero variance") != std::string::npos && n.find("x2") != std::string::npos;
  EXPECT_TRUE(mentioned);
}

TEST(Reliability, ConstantTotalsAndSingleItemAreUndefined) {
  // Every respondent has the same sum: total variance 0.
  const ReliabilityResult flat = AnalyzeReliability(Covariance({{1, 3}, {2, 2}, {3, 1}}), 3, {"a", "b"});
  EXPECT_TRUE(std::isnan(flat.alpha));
  EXPECT_EQ(flat.verdict, Verdict::kUndefined);
  EXPECT_FALSE(flat.notes.empty());
  const ReliabilityResult single = AnalyzeReliability(Covariance({{1}, {2}, {4}}), 3, {"a"});
  EXPECT_TRUE(std::isnan(single.alpha));
  EXPECT_NE(single.notes.at(0).find("at least 2 items"), std::string::npos);
}

// x1 = 1 2 3 4, x2 = 4 2 3 1: covariance -4/3, variances 5/3; total = 10/3 - 8/3 = 2/3 ->
// alpha = 2 (1 - (10/3)/(2/3)) = -8: negative, reported as poor with a hint.
TEST(Reliability, NegativeAlpha) {
  const ReliabilityResult r = AnalyzeReliability(Covariance({{1, 4}, {2, 2}, {3, 3}, {4, 1}}), 4, {"a", "b"});
  EXPECT_NEAR(r.alpha, -8.0, 1e-12);
  EXPECT_EQ(r.verdict, Verdict::kPoor);
  EXPECT_LT(r.citc[0], 0);
  bool hint = false;
  for (const auto& n : r.notes) hint |= n.find("reverse") != std::string::npos;
  EXPECT_TRUE(hint);
}

TEST(Reliability, VerdictBands) {
  EXPECT_EQ(VerdictFor(0.95), Verdict::kHigh);
  EXPECT_EQ(VerdictFor(0.8), Verdict::kHigh);
  EXPECT_EQ(VerdictFor(0.7999), Verdict::kGood);
  EXPECT_EQ(VerdictFor(0.7), Verdict::kGood);
  EXPECT_EQ(VerdictFor(0.6999), Verdict::kAcceptable);
  EXPECT_EQ(VerdictFor(0.6), Verdict::kAcceptable);
  EXPECT_EQ(VerdictFor(0.5999), Verdict::kPoor);
  EXPECT_EQ(VerdictFor(-1), Verdict::kPoor);
  EXPECT_EQ(VerdictFor(std::nan("")), Verdict::kUndefined);
  EXPECT_STREQ(VerdictName(Verdict::kAcceptable), "acceptable");
}

// Pearson correlation computed directly from two columns (independent of the covariance path).
double Pearson(const std::vector<double>& a, const std::vector<double>& b) {
  double ma = 0, mb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) ma += a[i], mb += b[i];
  ma /= a.size();
  mb /= b.size();
  double sab = 0, saa = 0, sbb = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    sab += (a[i] - ma) * (b[i] - mb);
    saa += (a[i] - ma) * (a[i] - ma);
    sbb += (b[i] - mb) * (b[i] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

// Independent checks on simulated data: alpha from the covariance matrix vs the
// variance-of-sums formula; standardised alpha from the mean inter-item correlation vs
// k/(k-1) (1 - k / sum R) vs the alpha of z-scored items; CITC vs a direct Pearson
// correlation with the rest score; alpha if deleted vs the sums formula on the reduced data.
TEST(Reliability, IndependentFormulasAgree) {
  for (std::uint64_t seed : {1u, 2u, 3u, 4u}) {
    SimulationOptions so;
    so.respondents = 40;
    so.seed = seed;
    so.missing_rate = 0;
    so.item_noise = 0.4 + 0.3 * seed;
    const RawResponses raw = SimulateResponses(SampleQuestionnaire(), so);
    ScoreRows rows;
    for (const auto& r : raw.rows) {
      std::vector<double> v;
      for (std::size_t c = 4; c < 8; ++c) v.push_back(std::stod(r.cells[c]));  // Q1..Q4
      rows.push_back(v);
    }
    const int k = 4;
    const SymMatrix cov = Covariance(rows);
    const ReliabilityResult res = AnalyzeReliability(cov, 40, {"Q1", "Q2", "Q3", "Q4"});
    SCOPED_TRACE(seed);
    EXPECT_NEAR(res.alpha, CronbachAlphaFromSums(rows), 1e-12);

    const SymMatrix corr = CorrelationFromCovariance(cov);
    double sum_r = 0;
    for (double x : corr.v) sum_r += x;
    EXPECT_NEAR(res.standardized_alpha, k / (k - 1.0) * (1.0 - k / sum_r), 1e-12);
    // z-score every item and take the ordinary alpha: equals the standardised alpha.
    ScoreRows z = rows;
    for (int i = 0; i < k; ++i) {
      const double m = [&] { double s = 0; for (auto& r : rows) s += r[i]; return s / rows.size(); }();
      const double sd = std::sqrt(cov(i, i));
      for (auto& r : z) r[i] = (r[i] - m) / sd;
    }
    EXPECT_NEAR(res.standardized_alpha, CronbachAlphaFromSums(z), 1e-12);

    for (int i = 0; i < k; ++i) {
      std::vector<double> item, rest;
      ScoreRows reduced;
      for (const auto& r : rows) {
        item.push_back(r[i]);
        double s = 0;
        std::vector<double> red;
        for (int j = 0; j < k; ++j)
          if (j != i) s += r[j], red.push_back(r[j]);
        rest.push_back(s);
        reduced.push_back(red);
      }
      EXPECT_NEAR(res.citc[i], Pearson(item, rest), 1e-12);
      EXPECT_NEAR(res.alpha_if_deleted[i], CronbachAlphaFromSums(reduced), 1e-12);
    }
  }
}

TEST(Reliability, PairwiseEqualsCompleteCaseWithoutMissing) {
  int min_n = 0;
  const SymMatrix a = Covariance(kHand), b = PairwiseCovariance(kHand, &min_n);
  EXPECT_EQ(min_n, 5);
  for (std::size_t i = 0; i < a.v.size(); ++i) EXPECT_DOUBLE_EQ(a.v[i], b.v[i]);
}

// Pairwise with a hole: x2 missing for R5 -> c12 uses R1..R4 only:
// x1 = 1 2 3 4 (mean 2.5), x2 = 2 2 4 4 (mean 3): products (-1.5)(-1) + (-0.5)(-1) + (0.5)(1) + (1.5)(1) = 4 -> 4/3.
TEST(Reliability, PairwiseUsesAvailablePairs) {
  ScoreRows rows = kHand;
  rows[4][1] = std::nan("");
  int min_n = 0;
  const SymMatrix c = PairwiseCovariance(rows, &min_n);
  EXPECT_EQ(min_n, 4);
  EXPECT_NEAR(c(0, 1), 4.0 / 3.0, 1e-12);
  EXPECT_DOUBLE_EQ(c(0, 0), 2.5);  // x1 still uses all 5
  EXPECT_DOUBLE_EQ(c(0, 2), 1.5);
  EXPECT_THROW(Covariance(rows), std::invalid_argument);
}

TEST(Reliability, CovarianceNeedsTwoRows) {
  EXPECT_THROW(Covariance({{1, 2, 3}}), std::invalid_argument);
  EXPECT_TRUE(std::isnan(CronbachAlphaFromSums({{1, 2, 3}})));
}

}  // namespace
}  // namespace vitrine::survey
