// Epsilon-SVR (libsvm), one regressor per floor coordinate, on standardised
// inputs and outputs. After training, the support vectors and coefficients are
// copied out and predictions use our own kernel sum, so a loaded model predicts
// exactly what the fitted one did.
#include <fmt/format.h>
#include <svm.h>

#include <cmath>
#include <mutex>
#include <stdexcept>

#include "vitrine/core/error.h"
#include "vitrine/mapping/models_internal.h"

namespace vitrine::mapping::internal {
namespace {

void SilentPrint(const char*) {}

struct Regressor {
  std::vector<Eigen::Vector2d> support;
  std::vector<double> coef;
  double rho = 0;
};

class SvrModel final : public MappingModel {
 public:
  SvrModel(const SvrOptions& options, std::string name) : options_(options), name_(std::move(name)) { options_.Check(); }
  std::string Name() const override { return name_; }
  bool fitted() const override { return fitted_; }

  void Fit(const Correspondences& data) override {
    RequireNonDegenerate(data, 4, "correspondences");
    input_ = Normalizer2d::Fit(ImagePoints(data));
    output_ = Normalizer2d::Fit(FloorPoints(data));
    const int n = static_cast<int>(data.size());
    // libsvm wants rows of (index, value) nodes terminated by index -1.
    std::vector<svm_node> nodes(3 * static_cast<std::size_t>(n));
    std::vector<svm_node*> rows(n);
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector2d q = input_.Apply(data[i].image);
      nodes[3 * i] = {1, q.x()};
      nodes[3 * i + 1] = {2, q.y()};
      nodes[3 * i + 2] = {-1, 0.0};
      rows[i] = &nodes[3 * i];
    }
    svm_parameter param{};
    param.svm_type = EPSILON_SVR;
    param.kernel_type = options_.kernel == SvrOptions::Kernel::kRbf ? RBF : POLY;
    param.degree = options_.degree;
    param.gamma = options_.gamma;
    param.coef0 = options_.coef0;
    param.cache_size = 64;
    param.eps = options_.tolerance;
    param.C = options_.c;
    param.p = options_.epsilon;
    param.shrinking = 1;
    param.probability = 0;
    {
      static std::once_flag once;
      std::call_once(once, [] { svm_set_print_string_function(&SilentPrint); });
    }
    for (int k = 0; k < 2; ++k) {
      std::vector<double> y(n);
      for (int i = 0; i < n; ++i) y[i] = output_.Apply(data[i].floor)(k);
      svm_problem problem{n, y.data(), rows.data()};
      if (const char* err = svm_check_parameter(&problem, &param)) throw OptionsError(fmt::format("libsvm: {}", err));
      svm_model* model = svm_train(&problem, &param);
      Regressor& r = regressor_[k];
      r = {};
      for (int s = 0; s < model->l; ++s) {
        const svm_node* sv = model->SV[s];
        Eigen::Vector2d p = Eigen::Vector2d::Zero();
        for (; sv->index != -1; ++sv) p(sv->index - 1) = sv->value;
        r.support.push_back(p);
        r.coef.push_back(model->sv_coef[0][s]);
      }
      r.rho = model->rho[0];
      svm_free_and_destroy_model(&model);
    }
    fitted_ = true;
  }

  Eigen::Vector2d Predict(const Eigen::Vector2d& uv) const override {
    if (!fitted_) throw std::logic_error("SVR used before Fit");
    const Eigen::Vector2d q = input_.Apply(uv);
    Eigen::Vector2d out;
    for (int k = 0; k < 2; ++k) {
      const Regressor& r = regressor_[k];
      double sum = 0;
      for (std::size_t s = 0; s < r.support.size(); ++s) sum += r.coef[s] * Kernel(r.support[s], q);
      out(k) = sum - r.rho;
    }
    return output_.Invert(out);
  }

  void ToJson(nlohmann::json& j) const override {
    j["kernel"] = options_.kernel == SvrOptions::Kernel::kRbf ? "rbf" : "poly";
    j["C"] = options_.c;
    j["epsilon"] = options_.epsilon;
    j["gamma"] = options_.gamma;
    j["degree"] = options_.degree;
    j["coef0"] = options_.coef0;
    input_.ToJson(j["input_normalizer"]);
    output_.ToJson(j["output_normalizer"]);
    for (int k = 0; k < 2; ++k) {
      nlohmann::json r;
      const Regressor& reg = regressor_[k];
      std::vector<double> sv;
      for (const auto& p : reg.support) {
        sv.push_back(p.x());
        sv.push_back(p.y());
      }
      r["support_vectors"] = sv;
      r["coef"] = reg.coef;
      r["rho"] = reg.rho;
      j["regressors"].push_back(r);
    }
  }

  void FromJson(const nlohmann::json& j, const std::string& what) override {
    const auto kernel = Get<std::string>(j, "kernel", what);
    if (kernel != (options_.kernel == SvrOptions::Kernel::kRbf ? "rbf" : "poly")) throw InputError(what, fmt::format("kernel '{}' does not match model {}", kernel, name_));
    options_.c = Get<double>(j, "C", what);
    options_.epsilon = Get<double>(j, "epsilon", what);
    options_.gamma = Get<double>(j, "gamma", what);
    options_.degree = Get<int>(j, "degree", what);
    options_.coef0 = Get<double>(j, "coef0", what);
    if (!j.contains("input_normalizer") || !j.contains("output_normalizer")) throw InputError(what, "missing normalisers");
    input_.FromJson(j["input_normalizer"], what);
    output_.FromJson(j["output_normalizer"], what);
    if (!j.contains("regressors") || !j["regressors"].is_array() || j["regressors"].size() != 2) throw InputError(what, "expected 2 regressors");
    for (int k = 0; k < 2; ++k) {
      const auto& r = j["regressors"][k];
      const auto sv = Get<std::vector<double>>(r, "support_vectors", what);
      const auto coef = Get<std::vector<double>>(r, "coef", what);
      if (sv.size() != 2 * coef.size()) throw InputError(what, "support vector / coefficient count mismatch");
      Regressor& reg = regressor_[k];
      reg = {};
      for (std::size_t s = 0; s < coef.size(); ++s) reg.support.emplace_back(sv[2 * s], sv[2 * s + 1]);
      reg.coef = coef;
      reg.rho = Get<double>(r, "rho", what);
    }
    fitted_ = true;
  }

 private:
  // Same definitions as libsvm's RBF and POLY kernels.
  double Kernel(const Eigen::Vector2d& a, const Eigen::Vector2d& b) const {
    if (options_.kernel == SvrOptions::Kernel::kRbf) return std::exp(-options_.gamma * (a - b).squaredNorm());
    return std::pow(options_.gamma * a.dot(b) + options_.coef0, options_.degree);
  }

  SvrOptions options_;
  std::string name_;
  Normalizer2d input_, output_;
  Regressor regressor_[2];
  bool fitted_ = false;
};

}  // namespace

std::unique_ptr<MappingModel> MakeSvrModel(const SvrOptions& options, const std::string& name) { return std::make_unique<SvrModel>(options, name); }

}  // namespace vitrine::mapping::internal
