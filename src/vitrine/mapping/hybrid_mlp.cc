#include "vitrine/mapping/hybrid_mlp.h"

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <numbers>
#include <stdexcept>

#include "vitrine/core/error.h"
#include "vitrine/mapping/models_internal.h"

namespace vitrine::mapping {
namespace {

using Eigen::MatrixXd;
using Map = Eigen::Map<MatrixXd>;
using ConstMap = Eigen::Map<const MatrixXd>;

enum class Act { kLinear, kSigmoid, kTanh };
constexpr Act kBlockActs[3] = {Act::kLinear, Act::kSigmoid, Act::kTanh};

// Layout of the flat parameter vector: per block W1 (4x2), b1 (4), W2 (2x4), b2 (2);
// then the weight block V1 (8x2), c1 (8), V2 (4x8), c2 (4). Column-major.
constexpr int kBlockSize = 4 * 2 + 4 + 2 * 4 + 2;
struct Offsets {
  static constexpr int W1(int k) { return k * kBlockSize; }
  static constexpr int B1(int k) { return k * kBlockSize + 8; }
  static constexpr int W2(int k) { return k * kBlockSize + 12; }
  static constexpr int B2(int k) { return k * kBlockSize + 20; }
  static constexpr int kV1 = 3 * kBlockSize;
  static constexpr int kC1 = kV1 + 16;
  static constexpr int kV2 = kC1 + 8;
  static constexpr int kC2 = kV2 + 32;
};
static_assert(Offsets::kC2 + 4 == HybridMlpModel::kParameterCount);

MatrixXd Activate(const MatrixXd& z, Act a) {
  switch (a) {
    case Act::kLinear: return z;
    case Act::kSigmoid: return (1.0 / (1.0 + (-z.array()).exp())).matrix();
    case Act::kTanh: return z.array().tanh().matrix();
  }
  return z;
}

// Derivative expressed through the activation's output h.
MatrixXd ActivateDerivative(const MatrixXd& h, Act a) {
  switch (a) {
    case Act::kLinear: return MatrixXd::Ones(h.rows(), h.cols());
    case Act::kSigmoid: return (h.array() * (1.0 - h.array())).matrix();
    case Act::kTanh: return (1.0 - h.array().square()).matrix();
  }
  return h;
}

// SplitMix64: a tiny portable generator (std distributions differ between libraries).
struct SplitMix {
  std::uint64_t state;
  double Uniform() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  }
};

struct Forward {
  MatrixXd h[3], b[3], g, w, out;
};

void RunForward(const Eigen::VectorXd& p, const MatrixXd& x, Forward& f) {
  const int n = static_cast<int>(x.cols());
  f.out = MatrixXd::Zero(2, n);
  const ConstMap v1(p.data() + Offsets::kV1, 8, 2), v2(p.data() + Offsets::kV2, 4, 8);
  const ConstMap c1(p.data() + Offsets::kC1, 8, 1), c2(p.data() + Offsets::kC2, 4, 1);
  f.g = ((v1 * x).colwise() + c1.col(0)).array().tanh().matrix();
  f.w = (v2 * f.g).colwise() + c2.col(0);
  for (int k = 0; k < 3; ++k) {
    const ConstMap w1(p.data() + Offsets::W1(k), 4, 2), b1(p.data() + Offsets::B1(k), 4, 1);
    const ConstMap w2(p.data() + Offsets::W2(k), 2, 4), b2(p.data() + Offsets::B2(k), 2, 1);
    f.h[k] = Activate((w1 * x).colwise() + b1.col(0), kBlockActs[k]);
    f.b[k] = (w2 * f.h[k]).colwise() + b2.col(0);
    f.out += (f.b[k].array().rowwise() * f.w.row(k).array()).matrix();
  }
  f.out += (x.array().rowwise() * f.w.row(3).array()).matrix();
}

}  // namespace

HybridMlpModel::HybridMlpModel(const MlpOptions& options) : options_(options) { options_.Check(); }

Eigen::VectorXd HybridMlpModel::InitialParameters(unsigned seed) {
  SplitMix rng{0x5EEDull * 2654435761ull + seed};
  Eigen::VectorXd p = Eigen::VectorXd::Zero(kParameterCount);
  auto xavier = [&](int offset, int rows, int cols) {
    const double limit = std::sqrt(6.0 / (rows + cols));
    for (int i = 0; i < rows * cols; ++i) p(offset + i) = (2 * rng.Uniform() - 1) * limit;
  };
  for (int k = 0; k < 3; ++k) {
    xavier(Offsets::W1(k), 4, 2);
    xavier(Offsets::W2(k), 2, 4);
  }
  xavier(Offsets::kV1, 8, 2);
  xavier(Offsets::kV2, 4, 8);
  // Start from an even mix of the three blocks plus the identity path.
  for (int k = 0; k < 3; ++k) p(Offsets::kC2 + k) = 1.0 / 3.0;
  p(Offsets::kC2 + 3) = 0.5;
  return p;
}

double HybridMlpModel::LossAndGradient(const Eigen::VectorXd& p, const MatrixXd& x, const MatrixXd& y, Eigen::VectorXd* gradient) {
  Forward f;
  RunForward(p, x, f);
  const int n = static_cast<int>(x.cols());
  const MatrixXd diff = f.out - y;
  const double loss = diff.squaredNorm() / (2.0 * n);
  if (!gradient) return loss;
  gradient->setZero(kParameterCount);
  Eigen::VectorXd& gr = *gradient;
  const MatrixXd d_out = diff / static_cast<double>(n);  // d loss / d out
  MatrixXd d_w(4, n);
  for (int k = 0; k < 3; ++k) {
    d_w.row(k) = (d_out.array() * f.b[k].array()).colwise().sum().matrix();
    const MatrixXd d_b = (d_out.array().rowwise() * f.w.row(k).array()).matrix();
    const ConstMap w2(p.data() + Offsets::W2(k), 2, 4);
    Map(gr.data() + Offsets::W2(k), 2, 4) = d_b * f.h[k].transpose();
    Map(gr.data() + Offsets::B2(k), 2, 1) = d_b.rowwise().sum();
    const MatrixXd d_z = ((w2.transpose() * d_b).array() * ActivateDerivative(f.h[k], kBlockActs[k]).array()).matrix();
    Map(gr.data() + Offsets::W1(k), 4, 2) = d_z * x.transpose();
    Map(gr.data() + Offsets::B1(k), 4, 1) = d_z.rowwise().sum();
  }
  d_w.row(3) = (d_out.array() * x.array()).colwise().sum().matrix();
  const ConstMap v2(p.data() + Offsets::kV2, 4, 8);
  Map(gr.data() + Offsets::kV2, 4, 8) = d_w * f.g.transpose();
  Map(gr.data() + Offsets::kC2, 4, 1) = d_w.rowwise().sum();
  const MatrixXd d_zg = ((v2.transpose() * d_w).array() * (1.0 - f.g.array().square())).matrix();
  Map(gr.data() + Offsets::kV1, 8, 2) = d_zg * x.transpose();
  Map(gr.data() + Offsets::kC1, 8, 1) = d_zg.rowwise().sum();
  return loss;
}

void HybridMlpModel::Fit(const Correspondences& data) {
  RequireNonDegenerate(data, 4, "correspondences");
  input_ = Normalizer2d::Fit(internal::ImagePoints(data));
  output_ = Normalizer2d::Fit(internal::FloorPoints(data));
  const int n = static_cast<int>(data.size());
  MatrixXd x(2, n), y(2, n);
  for (int i = 0; i < n; ++i) {
    x.col(i) = input_.Apply(data[i].image);
    y.col(i) = output_.Apply(data[i].floor);
  }
  params_ = InitialParameters(options_.seed);
  Eigen::VectorXd m = Eigen::VectorXd::Zero(kParameterCount), v = m, g(kParameterCount);
  loss_history_.clear();
  loss_history_.reserve(options_.epochs);
  Eigen::VectorXd best = params_;
  double best_loss = std::numeric_limits<double>::infinity();
  for (int t = 1; t <= options_.epochs; ++t) {
    const double loss = LossAndGradient(params_, x, y, &g);
    if (loss < best_loss) {
      best_loss = loss;
      best = params_;
    }
    // Cosine decay from learning_rate to final_learning_rate.
    const double progress = static_cast<double>(t - 1) / std::max(1, options_.epochs - 1);
    const double lr = options_.final_learning_rate + 0.5 * (options_.learning_rate - options_.final_learning_rate) * (1 + std::cos(std::numbers::pi * progress));
    m = options_.beta1 * m + (1 - options_.beta1) * g;
    v = options_.beta2 * v + (1 - options_.beta2) * g.cwiseAbs2();
    const double c1 = 1 - std::pow(options_.beta1, t), c2 = 1 - std::pow(options_.beta2, t);
    params_.array() -= lr * (m.array() / c1) / ((v.array() / c2).sqrt() + options_.adam_epsilon);
    loss_history_.push_back(LossAndGradient(params_, x, y, nullptr));
    if (!std::isfinite(loss_history_.back())) throw InputError("correspondences", "MLP training diverged (non-finite loss)");
  }
  if (loss_history_.back() <= best_loss) best = params_;
  params_ = best;
  fitted_ = true;
}

Eigen::Vector2d HybridMlpModel::Predict(const Eigen::Vector2d& uv) const {
  if (!fitted_) throw std::logic_error("MLP used before Fit");
  Forward f;
  RunForward(params_, input_.Apply(uv), f);
  return output_.Invert(f.out.col(0));
}

void HybridMlpModel::ToJson(nlohmann::json& j) const {
  j["epochs"] = options_.epochs;
  j["learning_rate"] = options_.learning_rate;
  j["seed"] = options_.seed;
  j["final_loss"] = loss_history_.empty() ? 0.0 : loss_history_.back();
  input_.ToJson(j["input_normalizer"]);
  output_.ToJson(j["output_normalizer"]);
  j["parameters"] = std::vector<double>(params_.data(), params_.data() + params_.size());
}

void HybridMlpModel::FromJson(const nlohmann::json& j, const std::string& what) {
  options_.epochs = internal::Get<int>(j, "epochs", what);
  options_.learning_rate = internal::Get<double>(j, "learning_rate", what);
  options_.seed = internal::Get<unsigned>(j, "seed", what);
  if (!j.contains("input_normalizer") || !j.contains("output_normalizer")) throw InputError(what, "missing normalisers");
  input_.FromJson(j["input_normalizer"], what);
  output_.FromJson(j["output_normalizer"], what);
  const auto p = internal::Get<std::vector<double>>(j, "parameters", what);
  if (static_cast<int>(p.size()) != kParameterCount) throw InputError(what, fmt::format("expected {} parameters, found {}", kParameterCount, p.size()));
  params_ = Eigen::Map<const Eigen::VectorXd>(p.data(), kParameterCount);
  if (!params_.allFinite()) throw InputError(what, "non-finite parameters");
  loss_history_.clear();
  fitted_ = true;
}

}  // namespace vitrine::mapping
