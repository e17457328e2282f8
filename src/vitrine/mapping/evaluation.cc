#include "vitrine/mapping/evaluation.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <opencv2/imgproc.hpp>
#include <random>

#include "vitrine/core/error.h"

namespace vitrine::mapping {

MappingErrorStats ComputeErrorStats(const Correspondences& data, const std::vector<Eigen::Vector2d>& predicted, int* failures) {
  if (predicted.size() != data.size()) throw std::invalid_argument("ComputeErrorStats: size mismatch");
  MappingErrorStats s;
  std::vector<double> err;
  Eigen::Vector2d mean = Eigen::Vector2d::Zero();
  int bad = 0;
  for (std::size_t i = 0; i < data.size(); ++i) {
    if (!predicted[i].allFinite()) {
      ++bad;
      continue;
    }
    err.push_back((predicted[i] - data[i].floor).norm());
    mean += data[i].floor;
  }
  if (failures) *failures = bad;
  s.count = static_cast<int>(err.size());
  if (err.empty()) {
    s.mean = s.median = s.max = s.rmse = std::numeric_limits<double>::quiet_NaN();
    s.r2 = std::numeric_limits<double>::quiet_NaN();
    return s;
  }
  mean /= static_cast<double>(err.size());
  double ss_res = 0, ss_tot = 0;
  for (std::size_t i = 0; i < data.size(); ++i) {
    if (!predicted[i].allFinite()) continue;
    ss_res += (predicted[i] - data[i].floor).squaredNorm();
    ss_tot += (data[i].floor - mean).squaredNorm();
  }
  s.mean = std::accumulate(err.begin(), err.end(), 0.0) / static_cast<double>(err.size());
  s.rmse = std::sqrt(ss_res / static_cast<double>(err.size()));
  s.max = *std::max_element(err.begin(), err.end());
  std::vector<double> sorted = err;
  std::sort(sorted.begin(), sorted.end());
  const std::size_t n = sorted.size();
  s.median = n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
  s.r2 = ss_tot > 0 ? 1.0 - ss_res / ss_tot : std::numeric_limits<double>::quiet_NaN();
  return s;
}

void CrossValidationOptions::Check() const {
  ProblemList p("cross-validation options");
  p.Require(folds >= 2, fmt::format("--folds must be >= 2, got {}", folds));
  p.Require(max_train >= 0, fmt::format("--train-size must be >= 0 (0: all), got {}", max_train));
  p.ThrowIfAny();
}

std::vector<ModelScore> CrossValidate(const Correspondences& data, const std::vector<std::string>& models, const MappingModelOptions& model_options, const CrossValidationOptions& options) {
  options.Check();
  if (static_cast<int>(data.size()) < 2 * options.folds) {
    throw InputError("correspondences", fmt::format("{} rows are too few for {}-fold cross-validation", data.size(), options.folds));
  }
  for (const auto& name : models) CreateMappingModel(name, model_options);  // unknown names fail before any work
  std::vector<int> order(data.size());
  std::iota(order.begin(), order.end(), 0);
  std::mt19937 rng(options.seed);
  // Fisher-Yates with our own index draw: std::shuffle's algorithm is library-specific.
  for (int i = static_cast<int>(order.size()) - 1; i > 0; --i) std::swap(order[i], order[rng() % static_cast<unsigned>(i + 1)]);
  std::vector<int> fold_of(data.size());
  for (std::size_t i = 0; i < order.size(); ++i) fold_of[order[i]] = static_cast<int>(i % options.folds);

  std::vector<ModelScore> scores;
  for (const auto& name : models) {
    ModelScore score;
    score.model = name;
    score.predicted.assign(data.size(), Eigen::Vector2d::Zero());
    for (int f = 0; f < options.folds; ++f) {
      Correspondences train;
      std::vector<int> test;
      for (int i : order) {  // shuffled order, so a training subset is a random one
        if (fold_of[i] == f) {
          test.push_back(i);
        } else if (options.max_train <= 0 || static_cast<int>(train.size()) < options.max_train) {
          train.push_back(data[i]);
        }
      }
      auto model = CreateMappingModel(name, model_options);
      const auto t0 = std::chrono::steady_clock::now();
      model->Fit(train);
      score.fit_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      for (int i : test) score.predicted[i] = model->Predict(data[i].image);
    }
    score.stats = ComputeErrorStats(data, score.predicted, &score.failures);
    scores.push_back(std::move(score));
  }
  return scores;
}

std::string FormatScoreTable(const std::vector<ModelScore>& scores, const std::string& unit) {
  std::string out = fmt::format("| model | mean [{0}] | median [{0}] | max [{0}] | RMSE [{0}] | R^2 | fit time [s] |\n", unit);
  out += "|---|---:|---:|---:|---:|---:|---:|\n";
  for (const auto& s : scores) {
    out += fmt::format("| {} | {:.4f} | {:.4f} | {:.4f} | {:.4f} | {:.6f} | {:.3f} |", s.model, s.stats.mean, s.stats.median, s.stats.max, s.stats.rmse, s.stats.r2, s.fit_seconds);
    if (s.failures > 0) out += fmt::format(" ({} non-finite predictions)", s.failures);
    out += "\n";
  }
  return out;
}

cv::Mat RenderScatterPlots(const Correspondences& data, const std::vector<ModelScore>& scores, int tile_size) {
  const int n_tiles = std::max<int>(1, static_cast<int>(scores.size()));
  const int cols = std::min(4, n_tiles);
  const int rows = (n_tiles + cols - 1) / cols;
  cv::Mat canvas(rows * tile_size, cols * tile_size, CV_8UC3, cv::Scalar(255, 255, 255));
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(1e300), hi = Eigen::Vector2d::Constant(-1e300);
  for (const auto& c : data) {
    lo = lo.cwiseMin(c.floor);
    hi = hi.cwiseMax(c.floor);
  }
  const Eigen::Vector2d pad = (hi - lo) * 0.08 + Eigen::Vector2d::Constant(1e-6);
  lo -= pad;
  hi += pad;
  const double span = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  const int margin = 34;
  const double scale = (tile_size - 2 * margin) / span;
  for (int t = 0; t < static_cast<int>(scores.size()); ++t) {
    const cv::Point origin((t % cols) * tile_size, (t / cols) * tile_size);
    // Floor plan view: X to the right, Y up.
    auto to_px = [&](const Eigen::Vector2d& p) {
      return cv::Point(origin.x + margin + static_cast<int>(std::lround((p.x() - lo.x()) * scale)),
                       origin.y + tile_size - margin - static_cast<int>(std::lround((p.y() - lo.y()) * scale)));
    };
    const ModelScore& s = scores[t];
    cv::rectangle(canvas, cv::Rect(origin.x + margin, origin.y + margin, tile_size - 2 * margin, tile_size - 2 * margin), cv::Scalar(200, 200, 200));
    const double worst = std::max(1e-9, s.stats.max);
    for (std::size_t i = 0; i < data.size(); ++i) {
      cv::circle(canvas, to_px(data[i].floor), 2, cv::Scalar(150, 150, 150), cv::FILLED);
    }
    for (std::size_t i = 0; i < data.size() && i < s.predicted.size(); ++i) {
      if (!s.predicted[i].allFinite()) continue;
      const double e = (s.predicted[i] - data[i].floor).norm() / worst;
      const cv::Scalar colour(255 * (1 - e), 60, 255 * e);  // blue (small) .. red (largest error)
      const cv::Point p = to_px(s.predicted[i]);
      cv::line(canvas, to_px(data[i].floor), p, colour, 1, cv::LINE_AA);
      cv::circle(canvas, p, 2, colour, cv::FILLED, cv::LINE_AA);
    }
    cv::putText(canvas, fmt::format("{}: mean {:.3f} max {:.3f} R2 {:.4f}", s.model, s.stats.mean, s.stats.max, s.stats.r2), origin + cv::Point(6, 20),
                cv::FONT_HERSHEY_SIMPLEX, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
    cv::putText(canvas, fmt::format("X {:.2f}..{:.2f}", lo.x(), lo.x() + span), origin + cv::Point(margin, tile_size - 10), cv::FONT_HERSHEY_SIMPLEX, 0.38,
                cv::Scalar(80, 80, 80), 1, cv::LINE_AA);
    cv::putText(canvas, fmt::format("Y {:.2f}..{:.2f}", lo.y(), lo.y() + span), origin + cv::Point(tile_size - margin - 110, tile_size - 10), cv::FONT_HERSHEY_SIMPLEX,
                0.38, cv::Scalar(80, 80, 80), 1, cv::LINE_AA);
  }
  return canvas;
}

}  // namespace vitrine::mapping
