#pragma once
// Internal-consistency statistics of a multi-item scale: Cronbach's alpha (raw and
// standardised), corrected item-total correlation (CITC), alpha if an item is deleted.
// Everything is computed from the k x k item covariance matrix, so complete-case and
// pairwise covariances share one code path.
#include <string>
#include <vector>

namespace vitrine::survey {

// Dense symmetric k x k matrix (row-major).
struct SymMatrix {
  int k = 0;
  std::vector<double> v;
  SymMatrix() = default;
  explicit SymMatrix(int size) : k(size), v(static_cast<std::size_t>(size) * size, 0.0) {}
  double& operator()(int i, int j) { return v[static_cast<std::size_t>(i) * k + j]; }
  double operator()(int i, int j) const { return v[static_cast<std::size_t>(i) * k + j]; }
};

// scores[respondent][item]; NaN = missing.
using ScoreRows = std::vector<std::vector<double>>;

// Sample covariance (divisor n-1) of complete rows; throws std::invalid_argument on NaN,
// ragged rows or fewer than 2 rows.
SymMatrix Covariance(const ScoreRows& rows);

// Pairwise-complete covariance: entry (i,j) uses the rows where both i and j are present,
// with the means of those rows (as R's cov(use = "pairwise")). `min_pair_n` receives the
// smallest number of rows behind any entry. Entries with fewer than 2 rows are NaN.
SymMatrix PairwiseCovariance(const ScoreRows& rows, int* min_pair_n = nullptr);

// Correlation matrix from a covariance matrix; NaN where an item has zero variance.
SymMatrix CorrelationFromCovariance(const SymMatrix& cov);

// alpha = k/(k-1) * (1 - sum_i C_ii / sum_ij C_ij). NaN when k < 2 or the total variance is 0.
double CronbachAlpha(const SymMatrix& cov);

// Alpha from the variance of the respondents' sum scores (the textbook form; complete rows only):
// alpha = k/(k-1) * (1 - sum_i var(x_i) / var(sum_i x_i)). An independent check of CronbachAlpha.
double CronbachAlphaFromSums(const ScoreRows& rows);

enum class Verdict { kHigh, kGood, kAcceptable, kPoor, kUndefined };
// Bands as in seed A: >= 0.8 high, [0.7, 0.8) good, [0.6, 0.7) acceptable, < 0.6 poor.
Verdict VerdictFor(double alpha);
const char* VerdictName(Verdict v);

struct ReliabilityResult {
  int items = 0;
  int respondents = 0;      // rows behind the covariances (smallest pairwise n for pairwise data)
  double alpha = 0;         // NaN when undefined (see notes)
  double alpha_ci_low = 0;  // Feldt (1965) 95% confidence interval; NaN when undefined
  double alpha_ci_high = 0;
  double standardized_alpha = 0;           // k r / (1 + (k-1) r), r = mean inter-item correlation
  double mean_inter_item_correlation = 0;  // NaN when an item has zero variance
  Verdict verdict = Verdict::kUndefined;
  std::vector<double> citc;              // corrected item-total correlation per item (NaN: undefined)
  std::vector<double> alpha_if_deleted;  // alpha of the other k-1 items (NaN when k-1 < 2)
  std::vector<std::string> notes;        // why something is undefined, what looks wrong
};

// `names` (one per item) are used in notes. `respondents` is the n behind `cov` (for the
// confidence interval; <= 1 leaves it undefined).
ReliabilityResult AnalyzeReliability(const SymMatrix& cov, int respondents, const std::vector<std::string>& names);

}  // namespace vitrine::survey
