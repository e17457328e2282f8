#include "vitrine/survey/reliability.h"

#include <fmt/format.h>

#include <boost/math/distributions/fisher_f.hpp>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace vitrine::survey {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
// Item variances below this count as zero (answers are small integers, so a constant
// item gives exactly 0; this only absorbs round-off of recoded/averaged data).
constexpr double kZeroVariance = 1e-12;

SymMatrix Without(const SymMatrix& m, int drop) {
  SymMatrix out(m.k - 1);
  for (int i = 0, oi = 0; i < m.k; ++i) {
    if (i == drop) continue;
    for (int j = 0, oj = 0; j < m.k; ++j) {
      if (j == drop) continue;
      out(oi, oj++) = m(i, j);
    }
    ++oi;
  }
  return out;
}

}  // namespace

SymMatrix Covariance(const ScoreRows& rows) {
  if (rows.size() < 2) throw std::invalid_argument("Covariance: needs at least 2 rows");
  const int k = static_cast<int>(rows[0].size());
  std::vector<double> mean(k, 0.0);
  for (const auto& r : rows) {
    if (static_cast<int>(r.size()) != k) throw std::invalid_argument("Covariance: ragged rows");
    for (int i = 0; i < k; ++i) {
      if (std::isnan(r[i])) throw std::invalid_argument("Covariance: missing value in complete-case data");
      mean[i] += r[i];
    }
  }
  const double n = static_cast<double>(rows.size());
  for (double& m : mean) m /= n;
  SymMatrix cov(k);
  for (const auto& r : rows)
    for (int i = 0; i < k; ++i)
      for (int j = i; j < k; ++j) cov(i, j) += (r[i] - mean[i]) * (r[j] - mean[j]);
  for (int i = 0; i < k; ++i)
    for (int j = i; j < k; ++j) cov(j, i) = cov(i, j) = cov(i, j) / (n - 1);
  return cov;
}

SymMatrix PairwiseCovariance(const ScoreRows& rows, int* min_pair_n) {
  const int k = rows.empty() ? 0 : static_cast<int>(rows[0].size());
  SymMatrix cov(k);
  int min_n = std::numeric_limits<int>::max();
  for (int i = 0; i < k; ++i) {
    for (int j = i; j < k; ++j) {
      double si = 0, sj = 0;
      int n = 0;
      for (const auto& r : rows) {
        if (std::isnan(r[i]) || std::isnan(r[j])) continue;
        si += r[i];
        sj += r[j];
        ++n;
      }
      min_n = std::min(min_n, n);
      if (n < 2) {
        cov(i, j) = cov(j, i) = kNaN;
        continue;
      }
      const double mi = si / n, mj = sj / n;
      double s = 0;
      for (const auto& r : rows) {
        if (std::isnan(r[i]) || std::isnan(r[j])) continue;
        s += (r[i] - mi) * (r[j] - mj);
      }
      cov(i, j) = cov(j, i) = s / (n - 1);
    }
  }
  if (min_pair_n) *min_pair_n = k == 0 ? 0 : min_n;
  return cov;
}

SymMatrix CorrelationFromCovariance(const SymMatrix& cov) {
  SymMatrix r(cov.k);
  for (int i = 0; i < cov.k; ++i)
    for (int j = 0; j < cov.k; ++j) {
      const double d = cov(i, i) * cov(j, j);
      r(i, j) = (cov(i, i) <= kZeroVariance || cov(j, j) <= kZeroVariance) ? kNaN
                : i == j                                                  ? 1.0
                                                                          : cov(i, j) / std::sqrt(d);
    }
  return r;
}

double CronbachAlpha(const SymMatrix& cov) {
  const int k = cov.k;
  if (k < 2) return kNaN;
  double diag = 0, total = 0;
  for (int i = 0; i < k; ++i) {
    diag += cov(i, i);
    for (int j = 0; j < k; ++j) total += cov(i, j);
  }
  if (!(total > kZeroVariance)) return kNaN;
  return k / (k - 1.0) * (1.0 - diag / total);
}

double CronbachAlphaFromSums(const ScoreRows& rows) {
  if (rows.size() < 2 || rows[0].size() < 2) return kNaN;
  const std::size_t k = rows[0].size();
  const double n = static_cast<double>(rows.size());
  auto variance = [&](auto value_of) {
    double mean = 0;
    for (const auto& r : rows) mean += value_of(r);
    mean /= n;
    double ss = 0;
    for (const auto& r : rows) ss += (value_of(r) - mean) * (value_of(r) - mean);
    return ss / (n - 1);
  };
  double item_var_sum = 0;
  for (std::size_t i = 0; i < k; ++i) item_var_sum += variance([i](const std::vector<double>& r) { return r[i]; });
  const double sum_var = variance([](const std::vector<double>& r) {
    double s = 0;
    for (double x : r) s += x;
    return s;
  });
  if (!(sum_var > kZeroVariance)) return kNaN;
  return k / (k - 1.0) * (1.0 - item_var_sum / sum_var);
}

Verdict VerdictFor(double alpha) {
  if (std::isnan(alpha)) return Verdict::kUndefined;
  if (alpha >= 0.8) return Verdict::kHigh;
  if (alpha >= 0.7) return Verdict::kGood;
  if (alpha >= 0.6) return Verdict::kAcceptable;
  return Verdict::kPoor;
}

const char* VerdictName(Verdict v) {
  switch (v) {
    case Verdict::kHigh: return "high";
    case Verdict::kGood: return "good";
    case Verdict::kAcceptable: return "acceptable";
    case Verdict::kPoor: return "poor";
    case Verdict::kUndefined: break;
  }
  return "undefined";
}

ReliabilityResult AnalyzeReliability(const SymMatrix& cov, int respondents, const std::vector<std::string>& names) {
  const int k = cov.k;
  if (static_cast<int>(names.size()) != k) throw std::invalid_argument("AnalyzeReliability: one name per item");
  ReliabilityResult res;
  res.items = k;
  res.respondents = respondents;
  res.alpha = res.alpha_ci_low = res.alpha_ci_high = kNaN;
  res.standardized_alpha = res.mean_inter_item_correlation = kNaN;
  res.citc.assign(k, kNaN);
  res.alpha_if_deleted.assign(k, kNaN);
  for (double x : cov.v) {
    if (std::isnan(x)) {
      res.notes.push_back("some item pairs have fewer than 2 joint answers; reliability is undefined");
      return res;
    }
  }
  if (k < 2) {
    res.notes.push_back("a single item has no internal consistency (alpha needs at least 2 items)");
    return res;
  }

  std::vector<std::string> constant;
  for (int i = 0; i < k; ++i)
    if (cov(i, i) <= kZeroVariance) constant.push_back(names[i]);

  res.alpha = CronbachAlpha(cov);
  res.verdict = VerdictFor(res.alpha);
  if (std::isnan(res.alpha)) {
    res.notes.push_back("every respondent gave the same total score (zero total variance); alpha is undefined");
  } else if (res.alpha < 0) {
    res.notes.push_back(
        "alpha is negative: items correlate negatively on average (a reverse-worded item not marked 'reverse'?)");
  }
  if (!std::isnan(res.alpha) && respondents > 1) {
    // Feldt: (1 - alpha_hat) / (1 - alpha) ~ F(n-1, (n-1)(k-1)).
    const double df1 = respondents - 1.0, df2 = (respondents - 1.0) * (k - 1.0);
    const boost::math::fisher_f f(df1, df2);
    res.alpha_ci_low = 1.0 - (1.0 - res.alpha) * boost::math::quantile(f, 0.975);
    res.alpha_ci_high = 1.0 - (1.0 - res.alpha) * boost::math::quantile(f, 0.025);
  }

  if (constant.empty()) {
    const SymMatrix r = CorrelationFromCovariance(cov);
    double sum = 0;
    for (int i = 0; i < k; ++i)
      for (int j = i + 1; j < k; ++j) sum += r(i, j);
    const double rbar = sum / (k * (k - 1) / 2.0);
    res.mean_inter_item_correlation = rbar;
    const double denom = 1.0 + (k - 1) * rbar;
    res.standardized_alpha = std::abs(denom) > 1e-15 ? k * rbar / denom : kNaN;
  } else {
    std::string list;
    for (const auto& c : constant) list += (list.empty() ? "" : ", ") + c;
    res.notes.push_back(fmt::format(
        "zero variance (everyone gave the same answer): {}; its correlations and the standardised alpha are undefined",
        list));
  }

  // CITC: correlation of item i with the sum of the other items, all from the covariances:
  // cov(x_i, R) = sum_{j != i} C_ij, var(R) = sum_{j,l != i} C_jl.
  double total = 0;
  for (double x : cov.v) total += x;
  for (int i = 0; i < k; ++i) {
    double row = 0;
    for (int j = 0; j < k; ++j) row += cov(i, j);
    const double cov_rest = row - cov(i, i);
    const double var_rest = total - 2 * row + cov(i, i);
    if (cov(i, i) > kZeroVariance && var_rest > kZeroVariance) {
      res.citc[i] = cov_rest / std::sqrt(cov(i, i) * var_rest);
    }
    if (k >= 3) res.alpha_if_deleted[i] = CronbachAlpha(Without(cov, i));
  }
  for (int i = 0; i < k; ++i) {
    if (!std::isnan(res.citc[i]) && res.citc[i] < 0) {
      res.notes.push_back(fmt::format("{} correlates negatively with the rest of its group (reverse-worded?)", names[i]));
    } else if (!std::isnan(res.citc[i]) && res.citc[i] < 0.3) {
      res.notes.push_back(fmt::format("{} has a weak corrected item-total correlation ({:.2f} < 0.30)", names[i],
                                      res.citc[i]));
    }
    if (!std::isnan(res.alpha_if_deleted[i]) && !std::isnan(res.alpha) && res.alpha_if_deleted[i] > res.alpha + 1e-12) {
      res.notes.push_back(fmt::format("deleting {} would raise alpha from {:.3f} to {:.3f}", names[i], res.alpha,
                                      res.alpha_if_deleted[i]));
    }
  }
  if (k == 2) res.notes.push_back("2 items: alpha if item deleted is undefined (one item would remain)");
  return res;
}

}  // namespace vitrine::survey
