// Linear regression on the monomials u^i v^j (i + j <= degree) of standardised
// pixel coordinates, one least-squares fit per floor coordinate.
#include <fmt/format.h>

#include <Eigen/QR>
#include <cmath>
#include <stdexcept>

#include "vitrine/core/error.h"
#include "vitrine/mapping/models_internal.h"

namespace vitrine::mapping::internal {
namespace {

int MonomialCount(int degree) { return (degree + 1) * (degree + 2) / 2; }

void Monomials(const Eigen::Vector2d& q, int degree, double* out) {
  int k = 0;
  for (int total = 0; total <= degree; ++total) {
    for (int i = total; i >= 0; --i) out[k++] = std::pow(q.x(), i) * std::pow(q.y(), total - i);
  }
}

class PolynomialModel final : public MappingModel {
 public:
  explicit PolynomialModel(const PolynomialOptions& options) : options_(options) { options_.Check(); }
  std::string Name() const override { return fmt::format("poly{}", options_.degree); }
  bool fitted() const override { return coefficients_.size() > 0; }

  void Fit(const Correspondences& data) override {
    const int m = MonomialCount(options_.degree);
    RequireNonDegenerate(data, static_cast<std::size_t>(m), "correspondences");
    input_ = Normalizer2d::Fit(ImagePoints(data));
    const int n = static_cast<int>(data.size());
    Eigen::MatrixXd a(n, m);
    Eigen::MatrixXd b(n, 2);
    std::vector<double> row(m);
    for (int r = 0; r < n; ++r) {
      Monomials(input_.Apply(data[r].image), options_.degree, row.data());
      for (int c = 0; c < m; ++c) a(r, c) = row[c];
      b.row(r) = data[r].floor.transpose();
    }
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
    if (qr.rank() < m) {
      throw InputError("correspondences", fmt::format("degenerate for a degree-{} polynomial: the design matrix has rank {} < {}", options_.degree, qr.rank(), m));
    }
    coefficients_ = qr.solve(b);
  }

  Eigen::Vector2d Predict(const Eigen::Vector2d& uv) const override {
    if (!fitted()) throw std::logic_error("poly model used before Fit");
    Eigen::VectorXd row(coefficients_.rows());
    Monomials(input_.Apply(uv), options_.degree, row.data());
    return coefficients_.transpose() * row;
  }

  void ToJson(nlohmann::json& j) const override {
    j["degree"] = options_.degree;
    input_.ToJson(j["input_normalizer"]);
    j["coefficients_x"] = std::vector<double>(coefficients_.col(0).data(), coefficients_.col(0).data() + coefficients_.rows());
    j["coefficients_y"] = std::vector<double>(coefficients_.col(1).data(), coefficients_.col(1).data() + coefficients_.rows());
  }

  void FromJson(const nlohmann::json& j, const std::string& what) override {
    const int degree = Get<int>(j, "degree", what);
    if (degree != options_.degree) throw InputError(what, fmt::format("degree {} does not match model {}", degree, Name()));
    if (!j.contains("input_normalizer")) throw InputError(what, "missing field 'input_normalizer'");
    input_.FromJson(j["input_normalizer"], what);
    const auto cx = Get<std::vector<double>>(j, "coefficients_x", what);
    const auto cy = Get<std::vector<double>>(j, "coefficients_y", what);
    const auto m = static_cast<std::size_t>(MonomialCount(degree));
    if (cx.size() != m || cy.size() != m) throw InputError(what, fmt::format("expected {} coefficients per coordinate", m));
    coefficients_.resize(static_cast<int>(m), 2);
    for (std::size_t i = 0; i < m; ++i) {
      coefficients_(static_cast<int>(i), 0) = cx[i];
      coefficients_(static_cast<int>(i), 1) = cy[i];
    }
  }

 private:
  PolynomialOptions options_;
  Normalizer2d input_;
  Eigen::MatrixXd coefficients_;  // monomials x 2
};

}  // namespace

std::unique_ptr<MappingModel> MakePolynomialModel(const PolynomialOptions& options) { return std::make_unique<PolynomialModel>(options); }

}  // namespace vitrine::mapping::internal
