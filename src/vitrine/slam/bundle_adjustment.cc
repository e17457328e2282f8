#include "vitrine/slam/bundle_adjustment.h"

#include <ceres/ceres.h>

#include <Eigen/Cholesky>
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>

#include "vitrine/core/error.h"

namespace vitrine::slam {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

constexpr double kMinDepth = 1e-6;  // metres; nearer (or behind): no valid projection

// ---------------------------------------------------------------------------------------------
// Shared projection model. A pose is perturbed on the left, camera_from_world <- Exp(d) *
// camera_from_world with d = (rho, phi) (translation, rotation), retracted as
// R <- Exp(phi) R, t <- Exp(phi) t + rho; so d p_cam / d rho = I, d p_cam / d phi = -[p_cam]x.

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Eigen::Quaterniond ExpSo3(const Eigen::Vector3d& phi) {
  const double angle = phi.norm();
  if (angle < 1e-10) return Eigen::Quaterniond(1, 0.5 * phi.x(), 0.5 * phi.y(), 0.5 * phi.z()).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, phi / angle));
}

Eigen::Vector3d LogSo3(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in.normalized();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const double s = q.vec().norm();
  if (s < 1e-10) return 2 * q.vec();
  return 2 * std::atan2(s, q.w()) / s * q.vec();
}

struct Intrinsics {
  double fx, fy, cx, cy, bf;  // bf = fx * baseline
};

// Whitened observation: measurement, 1/sigma and the thresholds for its dimension.
struct Measurement {
  double u, v, ur;  // ur: NaN for mono
  double inv_sigma;
  double disparity_inv_sigma;  // > 0: RGB-D disparity residual
  bool stereo;
  int dim() const { return stereo ? 3 : 2; }
};

Measurement MakeMeasurement(const Observation& o) {
  Measurement m;
  m.u = o.pixel.x();
  m.v = o.pixel.y();
  m.ur = o.right_u;
  m.stereo = std::isfinite(o.right_u);
  m.inv_sigma = 1 / std::sqrt(o.sigma2);
  m.disparity_inv_sigma = o.disparity_sigma > 0 ? 1 / o.disparity_sigma : 0;
  return m;
}

// Whitened residual r (dim rows) of p_cam and, when `dr_dpc` is given, its Jacobian
// (dim x 3, row-major). False when the point is not in front of the camera.
inline bool ProjectResidual(const Intrinsics& k, const Measurement& m, const Eigen::Vector3d& pc, double* r,
                            double* dr_dpc) {
  if (!(pc.z() > kMinDepth)) return false;
  const double iz = 1 / pc.z();
  const double s = m.inv_sigma;
  const double u = k.fx * pc.x() * iz + k.cx;
  r[0] = s * (u - m.u);
  r[1] = s * (k.fy * pc.y() * iz + k.cy - m.v);
  if (m.stereo) {
    if (m.disparity_inv_sigma > 0) r[2] = m.disparity_inv_sigma * (k.bf * iz - (m.u - m.ur));
    else r[2] = s * (u - k.bf * iz - m.ur);
  }
  if (dr_dpc) {
    const double iz2 = iz * iz;
    dr_dpc[0] = s * k.fx * iz;
    dr_dpc[1] = 0;
    dr_dpc[2] = -s * k.fx * pc.x() * iz2;
    dr_dpc[3] = 0;
    dr_dpc[4] = s * k.fy * iz;
    dr_dpc[5] = -s * k.fy * pc.y() * iz2;
    if (m.stereo && m.disparity_inv_sigma > 0) {
      dr_dpc[6] = 0;
      dr_dpc[7] = 0;
      dr_dpc[8] = -m.disparity_inv_sigma * k.bf * iz2;
    } else if (m.stereo) {
      dr_dpc[6] = s * k.fx * iz;
      dr_dpc[7] = 0;
      dr_dpc[8] = s * (k.bf - k.fx * pc.x()) * iz2;
    }
  }
  return true;
}

// Squared whitened error (chi2), or +inf when the point is not in front.
double Chi2(const Intrinsics& k, const Measurement& m, const Eigen::Vector3d& pc) {
  double r[3];
  if (!ProjectResidual(k, m, pc, r, nullptr)) return std::numeric_limits<double>::infinity();
  return r[0] * r[0] + r[1] * r[1] + (m.stereo ? r[2] * r[2] : 0);
}

void RequireIntrinsics(const PinholeCamera& camera, double baseline, const char* what) {
  if (!(camera.fx > 0 && camera.fy > 0 && std::isfinite(camera.cx) && std::isfinite(camera.cy)))
    throw std::invalid_argument(std::string(what) + ": the camera's focal lengths must be positive");
  if (!(baseline >= 0 && std::isfinite(baseline)))
    throw std::invalid_argument(std::string(what) + ": baseline must be >= 0");
}

void RequireObservation(const Observation& o, int index, double baseline, const char* what) {
  if (!(o.sigma2 > 0 && std::isfinite(o.sigma2)))
    throw std::invalid_argument(std::string(what) + ": observation " + std::to_string(index) + " has sigma2 <= 0");
  if (!o.pixel.allFinite())
    throw std::invalid_argument(std::string(what) + ": observation " + std::to_string(index) +
                                " has a non-finite pixel");
  if (std::isfinite(o.right_u) && !(baseline > 0))
    throw std::invalid_argument(std::string(what) + ": observation " + std::to_string(index) +
                                " has right_u but the baseline is not > 0");
}

// ---------------------------------------------------------------------------------------------
// Ceres pieces for bundle adjustment.

// A pose block: 7 doubles, Eigen quaternion (x, y, z, w) then translation, camera_from_world.
using PoseBlock = std::array<double, 7>;

PoseBlock ToBlock(const Eigen::Isometry3d& pose) {
  PoseBlock b;
  const Eigen::Quaterniond q = Eigen::Quaterniond(pose.linear()).normalized();
  b[0] = q.x();
  b[1] = q.y();
  b[2] = q.z();
  b[3] = q.w();
  b[4] = pose.translation().x();
  b[5] = pose.translation().y();
  b[6] = pose.translation().z();
  return b;
}

Eigen::Isometry3d FromBlock(const PoseBlock& b) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = Eigen::Quaterniond(b[3], b[0], b[1], b[2]).normalized().toRotationMatrix();
  pose.translation() = Eigen::Vector3d(b[4], b[5], b[6]);
  return pose;
}

// SE(3) on the 7-vector with the left retraction above. The cost functions give their
// Jacobians directly in the 6 tangent coordinates (first six columns of the 7-wide ambient
// Jacobian, last column zero), so PlusJacobian is [I6; 0] and Ceres' product J * PlusJacobian
// is the tangent Jacobian itself: analytic derivatives without the quaternion's 4x3 chain.
class PoseManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    const Eigen::Map<const Eigen::Quaterniond> q(x);
    const Eigen::Map<const Eigen::Vector3d> t(x + 4), rho(delta);
    const Eigen::Quaterniond dq = ExpSo3(Eigen::Vector3d(delta[3], delta[4], delta[5]));
    Eigen::Map<Eigen::Quaterniond> q_out(x_plus_delta);
    Eigen::Map<Eigen::Vector3d> t_out(x_plus_delta + 4);
    q_out = (dq * q).normalized();
    t_out = dq * t + rho;
    return true;
  }
  bool PlusJacobian(const double*, double* jacobian) const override {
    Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> J(jacobian);
    J.setZero();
    J.topRows<6>().setIdentity();
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    const Eigen::Map<const Eigen::Quaterniond> qy(y), qx(x);
    const Eigen::Map<const Eigen::Vector3d> ty(y + 4), tx(x + 4);
    const Eigen::Quaterniond dq = (qy * qx.conjugate()).normalized();
    const Eigen::Vector3d phi = LogSo3(dq);
    const Eigen::Quaterniond dq_exact = ExpSo3(phi);
    Eigen::Map<Eigen::Vector3d> rho_out(y_minus_x), phi_out(y_minus_x + 3);
    rho_out = ty - dq_exact * tx;
    phi_out = phi;
    return true;
  }
  bool MinusJacobian(const double*, double* jacobian) const override {
    Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> J(jacobian);
    J.setZero();
    J.leftCols<6>().setIdentity();
    return true;
  }
};

// Reprojection of a world point (block 2, 3 doubles) into a pose (block 1, PoseBlock).
template <int kDim>
class ReprojectionCost final : public ceres::SizedCostFunction<kDim, 7, 3> {
 public:
  ReprojectionCost(const Intrinsics& k, const Measurement& m) : k_(k), m_(m) {}
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const Eigen::Map<const Eigen::Quaterniond> q(parameters[0]);
    const Eigen::Map<const Eigen::Vector3d> t(parameters[0] + 4), X(parameters[1]);
    const Eigen::Matrix3d R = q.toRotationMatrix();
    const Eigen::Vector3d pc = R * X + t;
    // 3-row buffers whatever kDim (m_.stereo == (kDim == 3)); the first kDim rows are used.
    double r[3] = {0, 0, 0};
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> dr_dpc3 = Eigen::Matrix3d::Zero();
    if (!ProjectResidual(k_, m_, pc, r, jacobians ? dr_dpc3.data() : nullptr)) return false;
    for (int i = 0; i < kDim; ++i) residuals[i] = r[i];
    if (jacobians) {
      const Eigen::Matrix<double, kDim, 3, Eigen::RowMajor> dr_dpc = dr_dpc3.template topRows<kDim>();
      if (jacobians[0]) {
        Eigen::Map<Eigen::Matrix<double, kDim, 7, Eigen::RowMajor>> J(jacobians[0]);
        J.template leftCols<3>() = dr_dpc;
        J.template middleCols<3>(3) = -dr_dpc * Skew(pc);
        J.col(6).setZero();
      }
      if (jacobians[1]) {
        Eigen::Map<Eigen::Matrix<double, kDim, 3, Eigen::RowMajor>> J(jacobians[1]);
        J = dr_dpc * R;
      }
    }
    return true;
  }

 private:
  Intrinsics k_;
  Measurement m_;
};

void FillSilentSolverOptions(ceres::Solver::Options& o, int max_iterations, int threads) {
  o.max_num_iterations = max_iterations;
  o.num_threads = threads;
  o.minimizer_progress_to_stdout = false;
  o.logging_type = ceres::SILENT;
}

ceres::Problem::Options BorrowingProblemOptions() {
  ceres::Problem::Options o;
  o.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  o.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  return o;
}

// Sum of squared whitened residual components and their count, over `inlier` observations.
struct SquaredSum {
  double sum = 0;
  int components = 0;
  double Rms() const { return components ? std::sqrt(sum / components) : 0; }
};

}  // namespace

void BundleOptions::Check() const {
  ProblemList p("bundle adjustment options");
  p.Require(huber_mono > 0, "huber_mono must be > 0");
  p.Require(huber_stereo > 0, "huber_stereo must be > 0");
  p.Require(max_iterations >= 1, "max_iterations must be >= 1");
  p.Require(outlier_rounds >= 1, "outlier_rounds must be >= 1");
  p.Require(threads >= 1, "threads must be >= 1");
  p.ThrowIfAny();
}

void PoseGraphOptions::Check() const {
  ProblemList p("pose graph options");
  p.Require(max_iterations >= 1, "max_iterations must be >= 1");
  p.Require(huber >= 0, "huber must be >= 0");
  p.ThrowIfAny();
}

BundleReport SolveBundle(BundleProblem& problem, const BundleOptions& options) {
  options.Check();
  const char* what = "SolveBundle";
  RequireIntrinsics(problem.camera, problem.baseline, what);
  const int num_poses = static_cast<int>(problem.poses.size());
  const int num_points = static_cast<int>(problem.points.size());
  if (problem.pose_fixed.size() != problem.poses.size())
    throw std::invalid_argument("SolveBundle: " + std::to_string(problem.poses.size()) + " poses but " +
                                std::to_string(problem.pose_fixed.size()) + " pose_fixed flags");
  if (!problem.point_fixed.empty() && problem.point_fixed.size() != problem.points.size())
    throw std::invalid_argument("SolveBundle: " + std::to_string(problem.points.size()) + " points but " +
                                std::to_string(problem.point_fixed.size()) + " point_fixed flags");
  const int num_obs = static_cast<int>(problem.observations.size());
  for (int i = 0; i < num_obs; ++i) {
    const Observation& o = problem.observations[i];
    if (o.pose < 0 || o.pose >= num_poses || o.point < 0 || o.point >= num_points)
      throw std::invalid_argument("SolveBundle: observation " + std::to_string(i) + " refers to pose " +
                                  std::to_string(o.pose) + " / point " + std::to_string(o.point) + " of " +
                                  std::to_string(num_poses) + " / " + std::to_string(num_points));
    RequireObservation(o, i, problem.baseline, what);
  }

  const Intrinsics k{problem.camera.fx, problem.camera.fy, problem.camera.cx, problem.camera.cy,
                     problem.camera.fx * problem.baseline};
  std::vector<PoseBlock> poses(num_poses);
  for (int i = 0; i < num_poses; ++i) poses[i] = ToBlock(problem.poses[i]);
  std::vector<Measurement> meas(num_obs);
  std::vector<std::unique_ptr<ceres::CostFunction>> costs(num_obs);
  for (int i = 0; i < num_obs; ++i) {
    meas[i] = MakeMeasurement(problem.observations[i]);
    if (meas[i].stereo)
      costs[i] = std::make_unique<ReprojectionCost<3>>(k, meas[i]);
    else
      costs[i] = std::make_unique<ReprojectionCost<2>>(k, meas[i]);
  }
  // Pose-to-matrix conversions once per round, not per observation.
  auto all_chi2 = [&]() {
    std::vector<Eigen::Isometry3d> iso(num_poses);
    for (int p = 0; p < num_poses; ++p) iso[p] = FromBlock(poses[p]);
    std::vector<double> chi2(num_obs);
    for (int i = 0; i < num_obs; ++i) {
      const Observation& o = problem.observations[i];
      chi2[i] = Chi2(k, meas[i], iso[o.pose] * problem.points[o.point]);
    }
    return chi2;
  };

  BundleReport report;
  const std::vector<double> initial_chi2 = all_chi2();
  report.inlier.resize(num_obs);
  for (int i = 0; i < num_obs; ++i) report.inlier[i] = std::isfinite(initial_chi2[i]);  // behind: never added

  ceres::HuberLoss loss_mono(options.huber_mono), loss_stereo(options.huber_stereo);
  PoseManifold manifold;
  const auto point_fixed = [&](int j) { return !problem.point_fixed.empty() && problem.point_fixed[j]; };
  const auto classify = [&](const std::vector<double>& chi2) {
    for (int i = 0; i < num_obs; ++i) report.inlier[i] = chi2[i] <= (meas[i].stereo ? kChi2Stereo95 : kChi2Mono95);
  };
  std::vector<char> pose_moved(num_poses, 0);

  for (int round = 0; round < options.outlier_rounds; ++round) {
    ceres::Problem ceres_problem(BorrowingProblemOptions());
    std::vector<char> pose_used(num_poses, 0), point_used(num_points, 0);
    for (int i = 0; i < num_obs; ++i) {
      if (!report.inlier[i]) continue;
      const Observation& o = problem.observations[i];
      ceres_problem.AddResidualBlock(costs[i].get(), meas[i].stereo ? &loss_stereo : &loss_mono, poses[o.pose].data(),
                                     problem.points[o.point].data());
      pose_used[o.pose] = 1;
      point_used[o.point] = 1;
    }
    auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
    int free_poses = 0, free_points = 0;
    for (int p = 0; p < num_poses; ++p) {
      if (!pose_used[p]) continue;
      ceres_problem.SetManifold(poses[p].data(), &manifold);
      if (problem.pose_fixed[p])
        ceres_problem.SetParameterBlockConstant(poses[p].data());
      else
        ++free_poses;
      ordering->AddElementToGroup(poses[p].data(), 1);
    }
    for (int j = 0; j < num_points; ++j) {
      if (!point_used[j]) continue;
      if (point_fixed(j))
        ceres_problem.SetParameterBlockConstant(problem.points[j].data());
      else
        ++free_points;
      ordering->AddElementToGroup(problem.points[j].data(), 0);
    }
    if (free_poses + free_points == 0) {
      classify(all_chi2());
      break;
    }
    for (int p = 0; p < num_poses; ++p) pose_moved[p] |= pose_used[p] && !problem.pose_fixed[p];

    ceres::Solver::Options solver_options;
    FillSilentSolverOptions(solver_options, options.max_iterations, options.threads);
    if (free_points > 0 && free_poses > 0) {
      // Points eliminated first; the reduced camera system of a local window is small and dense.
      // Measured (10 kf / 8000 obs and 40 kf / 12000 obs): DENSE_SCHUR as fast as SPARSE_SCHUR
      // or faster, ITERATIVE_SCHUR slower.
      solver_options.linear_solver_type = free_poses <= 60 ? ceres::DENSE_SCHUR : ceres::SPARSE_SCHUR;
      solver_options.linear_solver_ordering = ordering;
    } else {
      // Only poses or only points free: block-diagonal normal equations.
      solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
    }
    if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(solver_options.sparse_linear_algebra_library_type)) {
      if (solver_options.linear_solver_type == ceres::SPARSE_SCHUR)
        solver_options.linear_solver_type = ceres::DENSE_SCHUR;
      if (solver_options.linear_solver_type == ceres::SPARSE_NORMAL_CHOLESKY)
        solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    }
    ceres::Solver::Summary summary;
    ceres::Solve(solver_options, &ceres_problem, &summary);
    report.iterations += summary.num_successful_steps + summary.num_unsuccessful_steps;
    report.converged = summary.termination_type == ceres::CONVERGENCE;

    classify(all_chi2());
  }
  for (int p = 0; p < num_poses; ++p)
    if (pose_moved[p]) problem.poses[p] = FromBlock(poses[p]);

  const std::vector<double> final_chi2 = all_chi2();
  SquaredSum before, after;
  for (int i = 0; i < num_obs; ++i) {
    if (!report.inlier[i]) continue;
    ++report.inliers;
    const int dim = meas[i].dim();
    if (std::isfinite(initial_chi2[i])) {
      before.sum += initial_chi2[i];
      before.components += dim;
    }
    after.sum += final_chi2[i];
    after.components += dim;
  }
  report.initial_rms_px = before.Rms();
  report.final_rms_px = after.Rms();
  return report;
}

// ---------------------------------------------------------------------------------------------
// Pose-only optimisation: Levenberg-Marquardt on the 6x6 normal equations with Huber
// weights (IRLS), ORB-SLAM's 4 rounds of re-classification, no kernel in the last round.

namespace {

struct PoseTerm {
  Eigen::Vector3d X;
  Measurement m;
  double delta2;     // Huber threshold squared (on chi2)
  double delta;      // Huber threshold
  double threshold;  // chi2 outlier threshold
};

struct PoseEval {
  double cost = 0;  // robust cost over the active terms in front of the camera
  int behind = 0;   // active terms not in front
  Matrix6d H = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  int components = 0;
  int changed = 0;       // classify: terms whose inlier flag changed
  int beyond_delta = 0;  // classify: inliers in the kernel's linear part (chi2 > delta^2)
};

// Robust cost, normal equations H, g over the active terms. With `classify`, every term is
// first re-classified (inlier: in front and chi2 within its threshold; `active` and
// `inlier` updated) in the same pass, and `*inlier_sum` gets the inliers' squared error.
PoseEval EvaluatePose(const Intrinsics& k, const std::vector<PoseTerm>& terms, std::vector<char>& active,
                      const Eigen::Matrix3d& R, const Eigen::Vector3d& t, bool robust, bool classify = false,
                      std::vector<bool>* inlier = nullptr, double* inlier_sum = nullptr) {
  PoseEval e;
  for (std::size_t i = 0; i < terms.size(); ++i) {
    if (!classify && !active[i]) continue;
    const PoseTerm& term = terms[i];
    const Eigen::Vector3d pc = R * term.X + t;
    double r[3] = {0, 0, 0};
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> dr_dpc;
    const bool in_front = ProjectResidual(k, term.m, pc, r, dr_dpc.data());
    const int dim = term.m.dim();
    const double chi2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    if (classify) {
      const bool ok = in_front && chi2 <= term.threshold;
      e.changed += active[i] != ok;
      e.beyond_delta += ok && chi2 > term.delta2;
      active[i] = ok;
      (*inlier)[i] = ok;
      if (!ok) continue;
      *inlier_sum += chi2;
    }
    if (!in_front) {
      ++e.behind;
      continue;
    }
    double w = 1;
    if (robust && chi2 > term.delta2) {
      const double norm = std::sqrt(chi2);
      w = term.delta / norm;
      e.cost += 2 * term.delta * norm - term.delta2;
    } else {
      e.cost += chi2;
    }
    e.components += dim;
    for (int row = 0; row < dim; ++row) {
      // Row of d r / d (rho, phi): [d, -d^T [pc]x] = [d, pc x d].
      Vector6d j;
      const Eigen::Vector3d d(dr_dpc(row, 0), dr_dpc(row, 1), dr_dpc(row, 2));
      j.head<3>() = d;
      j.tail<3>() = pc.cross(d);
      const Vector6d wj = w * j;
      e.H.noalias() += wj * j.transpose();
      e.g += r[row] * wj;
    }
  }
  return e;
}

}  // namespace

PoseOnlyReport OptimisePose(Eigen::Isometry3d& camera_from_world, const std::vector<Eigen::Vector3d>& points,
                            const std::vector<Observation>& observations, const PinholeCamera& camera, double baseline,
                            const BundleOptions& options) {
  options.Check();
  const char* what = "OptimisePose";
  RequireIntrinsics(camera, baseline, what);
  const int n = static_cast<int>(observations.size());
  std::vector<PoseTerm> terms(n);
  for (int i = 0; i < n; ++i) {
    const Observation& o = observations[i];
    if (o.pose != 0)
      throw std::invalid_argument("OptimisePose: observation " + std::to_string(i) + " uses pose " +
                                  std::to_string(o.pose) + " (must be 0)");
    if (o.point < 0 || o.point >= static_cast<int>(points.size()))
      throw std::invalid_argument("OptimisePose: observation " + std::to_string(i) + " refers to point " +
                                  std::to_string(o.point) + " of " + std::to_string(points.size()));
    RequireObservation(o, i, baseline, what);
    PoseTerm& t = terms[i];
    t.X = points[o.point];
    t.m = MakeMeasurement(o);
    t.delta = t.m.stereo ? options.huber_stereo : options.huber_mono;
    t.delta2 = t.delta * t.delta;
    t.threshold = t.m.stereo ? kChi2Stereo95 : kChi2Mono95;
  }
  const Intrinsics k{camera.fx, camera.fy, camera.cx, camera.cy, camera.fx * baseline};

  Eigen::Quaterniond q(camera_from_world.linear());
  q.normalize();
  Eigen::Matrix3d R = q.toRotationMatrix();
  Eigen::Vector3d t = camera_from_world.translation();

  PoseOnlyReport report;
  report.inlier.assign(n, true);
  std::vector<char> active(n, 1);
  bool moved = false;
  double inlier_sum = 0;
  int inlier_components = 0;
  bool classified = false;
  constexpr int kRounds = 4;
  PoseEval current = EvaluatePose(k, terms, active, R, t, /*robust=*/true);
  for (int round = 0; round < kRounds; ++round) {
    const bool robust = round < kRounds - 1;  // the last round without the kernel
    if (current.components < 6) break;        // under-determined: keep the pose
    double lambda = 1e-5;                     // Marquardt: H + lambda diag(H)
    const double floor = 1e-12 * current.H.diagonal().maxCoeff();
    for (int it = 0; it < options.max_iterations; ++it) {
      Matrix6d A = current.H;
      A.diagonal() = A.diagonal() * (1 + lambda) + Vector6d::Constant(floor);
      const Vector6d step = -A.ldlt().solve(current.g);
      if (!step.allFinite()) break;
      const Eigen::Quaterniond dq = ExpSo3(step.tail<3>());
      const Eigen::Matrix3d R_new = dq.toRotationMatrix() * R;
      const Eigen::Vector3d t_new = dq * t + step.head<3>();
      PoseEval next = EvaluatePose(k, terms, active, R_new, t_new, robust);
      if (next.behind <= current.behind && next.cost < current.cost) {
        const double decrease = current.cost - next.cost;
        R = R_new;
        t = t_new;
        moved = true;
        // Converged: a step below 1e-8 (rad, m) or a relative decrease below 1e-5 (the
        // remaining pose change is then far below the noise).
        const bool done = step.squaredNorm() < 1e-16 || decrease <= 1e-5 * current.cost;
        current = std::move(next);
        lambda = std::max(lambda * 0.1, 1e-9);
        if (done) break;
      } else {
        if (step.squaredNorm() < 1e-16) break;
        lambda *= 10;
      }
    }
    // Re-orthonormalise; re-classify every observation and set up the next round in one pass.
    R = Eigen::Quaterniond(R).normalized().toRotationMatrix();
    inlier_sum = 0;
    current =
        EvaluatePose(k, terms, active, R, t, round + 1 < kRounds - 1, /*classify=*/true, &report.inlier, &inlier_sum);
    inlier_components = current.components;
    classified = true;
    if (current.components < 6) break;
    // Same set and the kernel's linear part unused (or the kernel kept): the next rounds
    // would return this pose again.
    const bool kernel_changes = robust != (round + 1 < kRounds - 1);
    if (current.changed == 0 && (!kernel_changes || current.beyond_delta == 0)) break;
  }
  if (!classified) {
    inlier_sum = 0;
    inlier_components = EvaluatePose(k, terms, active, R, t, false, true, &report.inlier, &inlier_sum).components;
  }

  if (moved) {
    camera_from_world = Eigen::Isometry3d::Identity();
    camera_from_world.linear() = R;
    camera_from_world.translation() = t;
  }
  report.inliers = static_cast<int>(std::count(report.inlier.begin(), report.inlier.end(), true));
  report.final_rms = inlier_components ? std::sqrt(inlier_sum / inlier_components) : 0;
  return report;
}

// ---------------------------------------------------------------------------------------------
// Pose graph.

namespace {

// r = L^T [ R_m^T (t_e - t_m) ; 2 vec(q_m^-1 q_e) ] with estimated a_from_b = (q_e, t_e)
// = inverse(world_from_a) * world_from_b and information = L L^T.
struct PoseGraphResidual {
  PoseGraphResidual(const Eigen::Isometry3d& a_from_b, const Matrix6d& sqrt_information)
      : q_m_inv(Eigen::Quaterniond(a_from_b.linear()).normalized().conjugate()),
        t_m(a_from_b.translation()),
        sqrt_info(sqrt_information) {}

  template <typename T>
  bool operator()(const T* qa_ptr, const T* ta_ptr, const T* qb_ptr, const T* tb_ptr, T* residual_ptr) const {
    const Eigen::Map<const Eigen::Quaternion<T>> qa(qa_ptr), qb(qb_ptr);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> ta(ta_ptr), tb(tb_ptr);
    const Eigen::Quaternion<T> qa_inv = qa.conjugate();
    const Eigen::Quaternion<T> q_e = qa_inv * qb;
    const Eigen::Matrix<T, 3, 1> t_e = qa_inv * (tb - ta);
    const Eigen::Quaternion<T> q_m_inv_t = q_m_inv.template cast<T>();
    Eigen::Quaternion<T> q_err = q_m_inv_t * q_e;
    const Eigen::Matrix<T, 3, 1> t_err = q_m_inv_t * (t_e - t_m.template cast<T>());
    const T sign = q_err.w() < T(0) ? T(-1) : T(1);
    Eigen::Matrix<T, 6, 1> r;
    r.template head<3>() = t_err;
    r.template tail<3>() = T(2) * sign * q_err.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> residual(residual_ptr);
    residual = sqrt_info.template cast<T>() * r;
    return true;
  }

  Eigen::Quaterniond q_m_inv;
  Eigen::Vector3d t_m;
  Matrix6d sqrt_info;
};

}  // namespace

PoseGraphReport OptimisePoseGraph(std::vector<Eigen::Isometry3d>& world_from_camera, const std::vector<bool>& fixed,
                                  const std::vector<PoseGraphEdge>& edges, const PoseGraphOptions& options) {
  options.Check();
  const int n = static_cast<int>(world_from_camera.size());
  if (!fixed.empty() && static_cast<int>(fixed.size()) != n)
    throw std::invalid_argument("OptimisePoseGraph: " + std::to_string(n) + " poses but " +
                                std::to_string(fixed.size()) + " fixed flags");
  std::vector<Matrix6d> sqrt_info(edges.size());
  for (std::size_t e = 0; e < edges.size(); ++e) {
    const PoseGraphEdge& edge = edges[e];
    if (edge.a < 0 || edge.a >= n || edge.b < 0 || edge.b >= n || edge.a == edge.b)
      throw std::invalid_argument("OptimisePoseGraph: edge " + std::to_string(e) + " joins nodes " +
                                  std::to_string(edge.a) + " and " + std::to_string(edge.b) + " of " +
                                  std::to_string(n));
    const Eigen::LLT<Matrix6d> llt(0.5 * (edge.information + edge.information.transpose()));
    if (llt.info() != Eigen::Success || !edge.information.allFinite())
      throw std::invalid_argument("OptimisePoseGraph: edge " + std::to_string(e) +
                                  " has an information matrix that is not positive definite");
    sqrt_info[e] = llt.matrixU();  // L^T
  }
  PoseGraphReport report;
  if (edges.empty()) return report;

  std::vector<std::array<double, 4>> q(n);
  std::vector<std::array<double, 3>> t(n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Quaterniond qi = Eigen::Quaterniond(world_from_camera[i].linear()).normalized();
    q[i] = {qi.x(), qi.y(), qi.z(), qi.w()};
    t[i] = {world_from_camera[i].translation().x(), world_from_camera[i].translation().y(),
            world_from_camera[i].translation().z()};
  }

  ceres::Problem::Options problem_options;
  problem_options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  std::vector<char> used(n, 0);
  for (std::size_t e = 0; e < edges.size(); ++e) {
    const PoseGraphEdge& edge = edges[e];
    auto* cost = new ceres::AutoDiffCostFunction<PoseGraphResidual, 6, 4, 3, 4, 3>(
        new PoseGraphResidual(edge.a_from_b, sqrt_info[e]));
    ceres::LossFunction* edge_loss = options.huber > 0 ? new ceres::HuberLoss(options.huber) : nullptr;
    problem.AddResidualBlock(cost, edge_loss, q[edge.a].data(), t[edge.a].data(), q[edge.b].data(), t[edge.b].data());
    used[edge.a] = used[edge.b] = 1;
  }
  ceres::EigenQuaternionManifold quaternion_manifold;
  std::vector<char> held(n, 0);
  for (int i = 0; i < n; ++i) held[i] = used[i] && !fixed.empty() && fixed[i];
  if (std::find(held.begin(), held.end(), 1) == held.end()) {
    // Gauge: hold the first node in the graph (node 0 when it has an edge).
    held[std::find(used.begin(), used.end(), 1) - used.begin()] = 1;
  }
  for (int i = 0; i < n; ++i) {
    if (!used[i]) continue;
    problem.SetManifold(q[i].data(), &quaternion_manifold);
    if (held[i]) {
      problem.SetParameterBlockConstant(q[i].data());
      problem.SetParameterBlockConstant(t[i].data());
    }
  }

  ceres::Solver::Options solver_options;
  FillSilentSolverOptions(solver_options, options.max_iterations, 1);
  solver_options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(solver_options.sparse_linear_algebra_library_type))
    solver_options.linear_solver_type = ceres::DENSE_QR;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  report.initial_cost = summary.initial_cost;
  report.final_cost = summary.final_cost;
  report.iterations = summary.num_successful_steps + summary.num_unsuccessful_steps;

  for (int i = 0; i < n; ++i) {
    if (!used[i] || held[i]) continue;  // held nodes keep their exact input
    world_from_camera[i] = Eigen::Isometry3d::Identity();
    world_from_camera[i].linear() =
        Eigen::Quaterniond(q[i][3], q[i][0], q[i][1], q[i][2]).normalized().toRotationMatrix();
    world_from_camera[i].translation() = Eigen::Vector3d(t[i][0], t[i][1], t[i][2]);
  }
  return report;
}

}  // namespace vitrine::slam
