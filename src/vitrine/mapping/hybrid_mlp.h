#pragma once
// Seed B's hybrid MLP for image -> floor mapping: three 2-4-2 blocks with
// linear, sigmoid and tanh hidden activations, and a 2-8-4 weight block (tanh
// hidden) whose outputs (alpha, beta, delta, gamma) mix them:
//   O = alpha * B1(I) + beta * B2(I) + delta * B3(I) + gamma * I
// on standardised input I and standardised targets. Trained full-batch with
// Adam on the MSE; initialisation uses our own seeded generator, so fits are
// bit-identical across runs and platforms with the same compiler.
#include <Eigen/Core>
#include <vector>

#include "vitrine/mapping/mapping_model.h"

namespace vitrine::mapping {

class HybridMlpModel final : public MappingModel {
 public:
  explicit HybridMlpModel(const MlpOptions& options = {});
  std::string Name() const override { return "mlp"; }
  bool fitted() const override { return fitted_; }
  void Fit(const Correspondences& data) override;
  Eigen::Vector2d Predict(const Eigen::Vector2d& uv) const override;
  void ToJson(nlohmann::json& j) const override;
  void FromJson(const nlohmann::json& j, const std::string& what) override;

  // Training MSE (standardised units) after each epoch of the last Fit.
  const std::vector<double>& loss_history() const { return loss_history_; }

  static constexpr int kParameterCount = 3 * (4 * 2 + 4 + 2 * 4 + 2) + (8 * 2 + 8 + 4 * 8 + 4);
  // Mean squared error over inputs x (2 x n) and targets y (2 x n), both
  // standardised, and its gradient w.r.t. `params` (exposed for a gradient check).
  static double LossAndGradient(const Eigen::VectorXd& params, const Eigen::MatrixXd& x, const Eigen::MatrixXd& y, Eigen::VectorXd* gradient);
  static Eigen::VectorXd InitialParameters(unsigned seed);

 private:
  MlpOptions options_;
  Normalizer2d input_, output_;
  Eigen::VectorXd params_;
  std::vector<double> loss_history_;
  bool fitted_ = false;
};

}  // namespace vitrine::mapping
