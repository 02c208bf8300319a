#include "bearing_nonlinear.h"

#include <ceres/ceres.h>

#include <cmath>

namespace lps::bearing {
namespace {

constexpr double kPi = 3.14159265358979323846;

inline double Value(double x) { return x; }
template <typename T, int N>
double Value(const ceres::Jet<T, N>& j) {
  return j.a;
}

struct BearingResidual {
  BearingResidual(const Eigen::Vector2d& l, double b, double s) : L(l), beta(b), inv_sigma(1.0 / s) {}
  template <typename T>
  bool operator()(const T* const p, T* r) const {
    using std::atan2;
    const T pred = atan2(T(L.y()) - p[1], T(L.x()) - p[0]) - p[2];
    T d = T(beta) - pred;
    // Wrap by a constant multiple of 2 pi (no effect on the derivative).
    const double dv = Value(d);
    d -= T(2 * kPi * std::round(dv / (2 * kPi)));
    r[0] = d * inv_sigma;
    return true;
  }
  Eigen::Vector2d L;
  double beta, inv_sigma;
};

}  // namespace

NonlinearResult SolveNonlinear(const Eigen::Vector2d* L, const double* beta, const double* sigma, int n,
                               const PlanarPose& start) {
  NonlinearResult out;
  double p[3] = {start.x, start.y, start.theta};
  ceres::Problem problem;
  for (int i = 0; i < n; ++i)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<BearingResidual, 1, 3>(
                                 new BearingResidual(L[i], beta[i], sigma ? sigma[i] : 1.0)),
                             nullptr, p);
  ceres::Solver::Options o;
  o.linear_solver_type = ceres::DENSE_QR;
  o.logging_type = ceres::SILENT;
  o.minimizer_progress_to_stdout = false;
  o.max_num_iterations = 100;
  o.function_tolerance = 1e-12;
  o.gradient_tolerance = 1e-14;
  o.parameter_tolerance = 1e-12;
  ceres::Solver::Summary summary;
  ceres::Solve(o, &problem, &summary);
  out.converged = summary.IsSolutionUsable() && summary.termination_type == ceres::CONVERGENCE;
  out.iterations = static_cast<int>(summary.iterations.size());
  out.cost = summary.final_cost;
  out.pose.x = p[0];
  out.pose.y = p[1];
  out.pose.theta = std::remainder(p[2], 2 * kPi);
  return out;
}

}  // namespace lps::bearing
