// lps::TinyLm: a small fixed-size Levenberg-Marquardt solver (header only).
//
// What it is: the trust-region loop of Ceres Solver 2.1's
// TrustRegionMinimizer with its LevenbergMarquardtStrategy and DENSE
// normal-equation step (ceres-solver.org; internal/ceres/trust_region_minimizer.cc,
// levenberg_marquardt_strategy.cc), with Ceres' default constants and its
// function / gradient / parameter tolerance tests, written out on fixed-size
// Eigen matrices in the spirit of ceres::TinySolver (include/ceres/tiny_solver.h):
// no preprocessing, no program building and no heap allocation per solve.
// Unlike TinySolver it follows Ceres' full minimizer (Jacobi scaling fixed at
// the start, the LM diagonal clamped to [min_lm_diagonal, max_lm_diagonal],
// invalid steps counted, a manifold for the parameters), so a problem solved
// here and with ceres::Solve takes the same steps up to rounding.
//
// The problem (template parameter F) gives the cost and its Gauss-Newton
// normal equations in its tangent space, so that a manifold (a quaternion, a
// pose) and per-block robust weights (IRLS) stay the problem's business:
//
//   struct F {
//     static constexpr int kNumParameters = D;   // tangent dimension (fixed)
//     using Parameters = ...;                    // a point (any copyable type)
//     // cost = 1/2 sum_i rho_i, hessian = sum_i w_i J_i^T J_i, gradient =
//     // sum_i w_i J_i^T f_i, in the tangent at x; false when not finite.
//     bool Evaluate(const Parameters& x, TinyLmEvaluation<D>* e) const;
//     void Plus(const Parameters& x, const Eigen::Matrix<double, D, 1>& delta, Parameters* out) const;
//     // Ceres' convergence tests, in the ambient coordinates Ceres would optimise:
//     double Norm(const Parameters& x) const;                        // |x|_2
//     double Distance(const Parameters& a, const Parameters& b) const;  // |a - b|_2
//     double GradientMaxNorm(const Parameters& x, const Eigen::Matrix<double, D, 1>& g) const;
//                                                   // |x - Plus(x, -g)|_inf, g in Ceres' tangent
//   };
//
// TinyLmResiduals<Functor> makes such a problem from a TinySolver-style
// functor on R^P with a fixed number of residuals (no loss);
// TinyLmEuclidean<D> is the manifold part of any problem on R^D.
//
// Beyond Ceres (both off by default, so the loop is Ceres' own): near the
// optimum a cost computed in floating point cannot measure progress smaller
// than its rounding noise, and Ceres then stops by chance anywhere within it.
// With TinyLmEvaluation::cost_noise set by the problem (the cost's rounding
// uncertainty), TinyLmOptions::stop_at_noise_floor stops (CONVERGENCE) once
// even the Gauss-Newton step cannot lower the cost by more than that noise,
// and max_polish_steps Gauss-Newton steps below the noise then take the
// result to the stationary point itself (not counted as iterations; a step
// is kept only when the cost does not rise above the noise). Stop at the
// noise floor only without a robust loss: with IRLS weights the model
// overstates the curvature along an outlier, so a small step there does not
// mean that the optimum is near.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

namespace lps {

struct TinyLmOptions {
  int max_num_iterations = 50;
  // Ceres' meanings: |cost change| <= function_tolerance * cost; max-norm of
  // the projected gradient <= gradient_tolerance; |step| <=
  // parameter_tolerance * (|x| + parameter_tolerance).
  double function_tolerance = 1e-6;
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;
  // Ceres::Solver::Options defaults.
  double initial_trust_region_radius = 1e4;
  double max_trust_region_radius = 1e16;
  double min_trust_region_radius = 1e-32;
  double min_lm_diagonal = 1e-6;
  double max_lm_diagonal = 1e32;
  double min_relative_decrease = 1e-3;
  int max_num_consecutive_invalid_steps = 5;
  // Beyond Ceres (see the header comment); off = Ceres' loop.
  bool stop_at_noise_floor = false;
  int max_polish_steps = 0;

  bool IsValid(std::string* error) const {
    auto fail = [error](const char* m) {
      if (error) *error = m;
      return false;
    };
    if (max_num_iterations < 0) return fail("TinyLmOptions: max_num_iterations must be >= 0");
    if (!(function_tolerance >= 0) || !(gradient_tolerance >= 0) || !(parameter_tolerance >= 0))
      return fail("TinyLmOptions: function_tolerance, gradient_tolerance and parameter_tolerance must be >= 0");
    if (!(min_trust_region_radius > 0) || !(initial_trust_region_radius >= min_trust_region_radius) ||
        !(max_trust_region_radius >= initial_trust_region_radius))
      return fail("TinyLmOptions: need 0 < min_trust_region_radius <= initial_trust_region_radius <= max_trust_region_radius");
    if (!(min_lm_diagonal > 0) || !(max_lm_diagonal >= min_lm_diagonal))
      return fail("TinyLmOptions: need 0 < min_lm_diagonal <= max_lm_diagonal");
    if (!(min_relative_decrease >= 0) || !(min_relative_decrease < 1))
      return fail("TinyLmOptions: min_relative_decrease must be in [0, 1)");
    if (max_num_consecutive_invalid_steps < 1) return fail("TinyLmOptions: max_num_consecutive_invalid_steps must be >= 1");
    if (max_polish_steps < 0) return fail("TinyLmOptions: max_polish_steps must be >= 0");
    return true;
  }
};

struct TinyLmSummary {
  enum class Termination {
    kConvergence,    // a tolerance test (or the noise floor) fired: x is a solution
    kNoConvergence,  // max_num_iterations reached
    kFailure,        // the cost could not be evaluated at the start, or too many invalid steps
  };
  Termination termination = Termination::kFailure;
  const char* message = "";  // a string literal (no allocation): which test ended the loop
  double initial_cost = 0;
  double final_cost = 0;     // at the returned x
  int iterations = 0;        // as Ceres' Summary::iterations.size(): iteration 0 included
  int polish_steps = 0;      // Gauss-Newton steps after convergence (not in `iterations`)
  bool IsSolutionUsable() const { return termination != Termination::kFailure; }
};

// What the problem's Evaluate fills in.
template <int D>
struct TinyLmEvaluation {
  double cost = 0;                       // 1/2 sum rho(|f_i|^2)
  Eigen::Matrix<double, D, D> hessian;   // Gauss-Newton: sum w_i J_i^T J_i
  Eigen::Matrix<double, D, 1> gradient;  // sum w_i J_i^T f_i
  double cost_noise = 0;                 // the cost's rounding uncertainty (0: unknown)
};

template <typename F>
class TinyLm {
 public:
  static constexpr int D = F::kNumParameters;
  using Parameters = typename F::Parameters;
  using VecD = Eigen::Matrix<double, D, 1>;
  using MatD = Eigen::Matrix<double, D, D>;
  using Evaluation = TinyLmEvaluation<D>;

  explicit TinyLm(const TinyLmOptions& options = {}) : o_(options) {}
  const TinyLmOptions& options() const { return o_; }

  // Minimises from *x (the options must be valid); *x is the last accepted
  // point on return, `last` (optional) its evaluation.
  TinyLmSummary Solve(const F& f, Parameters* x, Evaluation* last = nullptr) const {
    TinyLmSummary sum;
    double radius = o_.initial_trust_region_radius, decrease_factor = 2;
    bool reuse_diagonal = false;
    int invalid_steps = 0;
    double x_norm = -1;  // as Ceres: unset until the first successful step
    Evaluation cur;
    if (!f.Evaluate(*x, &cur)) {
      sum.termination = TinyLmSummary::Termination::kFailure;
      sum.message = "Residual and Jacobian evaluation failed.";
      sum.initial_cost = sum.final_cost = cur.cost;
      sum.iterations = 0;
      if (last) *last = cur;
      return sum;
    }
    sum.initial_cost = cur.cost;
    // Jacobi scaling from the Jacobian at the start: 1 / (1 + column norm).
    VecD scale;
    for (int i = 0; i < D; ++i) scale[i] = 1.0 / (1.0 + std::sqrt(cur.hessian(i, i)));
    VecD diagonal = VecD::Zero();
    int iteration = 0;
    bool successful = true;
    sum.iterations = 1;
    double gmax = f.GradientMaxNorm(*x, cur.gradient);
    while (true) {
      // FinalizeIterationAndCheckIfMinimizerCanContinue.
      if (iteration >= o_.max_num_iterations) {
        sum.termination = TinyLmSummary::Termination::kNoConvergence;
        sum.message = "Maximum number of iterations reached.";
        break;
      }
      if (successful && gmax <= o_.gradient_tolerance) {
        sum.termination = TinyLmSummary::Termination::kConvergence;
        sum.message = "Gradient tolerance reached.";
        break;
      }
      if (radius <= o_.min_trust_region_radius) {
        sum.termination = TinyLmSummary::Termination::kConvergence;
        sum.message = "Minimum trust region radius reached.";
        break;
      }
      ++iteration;
      successful = false;
      // LevenbergMarquardtStrategy::ComputeStep on the scaled Jacobian J S:
      // (S H S + diag / radius) y = -S g, delta = S y.
      const MatD Hs = scale.asDiagonal() * cur.hessian * scale.asDiagonal();
      if (!reuse_diagonal) diagonal = Hs.diagonal().cwiseMax(o_.min_lm_diagonal).cwiseMin(o_.max_lm_diagonal);
      reuse_diagonal = true;
      MatD A = Hs;
      A.diagonal() += diagonal / radius;
      const Eigen::LLT<MatD> llt(A);
      VecD delta = VecD::Zero();
      bool valid = false;
      double model_cost_change = 0;
      if (llt.info() == Eigen::Success) {
        const VecD y = llt.solve(-(scale.cwiseProduct(cur.gradient)));
        delta = scale.cwiseProduct(y);
        // -(J delta) . (f + J delta / 2)
        model_cost_change = -(cur.gradient.dot(delta) + 0.5 * delta.dot(cur.hessian * delta));
        valid = delta.allFinite() && model_cost_change > 0.0;
      }
      if (!valid) {
        if (++invalid_steps >= o_.max_num_consecutive_invalid_steps) {
          sum.termination = TinyLmSummary::Termination::kFailure;
          sum.message = "Number of consecutive invalid steps more than max_num_consecutive_invalid_steps.";
          sum.final_cost = cur.cost;
          if (last) *last = cur;
          return sum;
        }
        radius /= decrease_factor;  // StepIsInvalid = StepRejected
        decrease_factor *= 2;
        ++sum.iterations;
        continue;
      }
      invalid_steps = 0;
      // Beyond Ceres: when even the undamped step cannot decrease the cost by
      // more than its rounding noise, the cost cannot tell the remaining
      // steps apart: converged (Polish takes the Gauss-Newton steps).
      if (o_.stop_at_noise_floor && model_cost_change <= cur.cost_noise) {
        VecD gn;
        double gn_decrease;
        if (GaussNewton(scale, cur, &gn, &gn_decrease) && gn_decrease <= cur.cost_noise) {
          sum.termination = TinyLmSummary::Termination::kConvergence;
          sum.message = "Cost change below its rounding noise.";
          break;
        }
      }
      Parameters cand;
      f.Plus(*x, delta, &cand);
      Evaluation next;
      const bool evaluated = f.Evaluate(cand, &next);
      const double cand_cost = evaluated ? next.cost : std::numeric_limits<double>::max();
      // ParameterToleranceReached: the step in the ambient space.
      const double step_norm = f.Distance(*x, cand);
      if (step_norm <= o_.parameter_tolerance * (x_norm + o_.parameter_tolerance)) {
        sum.termination = TinyLmSummary::Termination::kConvergence;
        sum.message = "Parameter tolerance reached.";
        break;
      }
      // FunctionToleranceReached.
      if (std::fabs(cur.cost - cand_cost) <= o_.function_tolerance * cur.cost) {
        sum.termination = TinyLmSummary::Termination::kConvergence;
        sum.message = "Function tolerance reached.";
        break;
      }
      const double relative_decrease = (cur.cost - cand_cost) / model_cost_change;
      if (evaluated && relative_decrease > o_.min_relative_decrease) {
        *x = cand;
        x_norm = f.Norm(*x);
        cur = next;
        gmax = f.GradientMaxNorm(*x, cur.gradient);
        successful = true;
        const double t = 2 * relative_decrease - 1;
        radius = std::min(o_.max_trust_region_radius, radius / std::max(1.0 / 3.0, 1.0 - t * t * t));
        decrease_factor = 2;
        reuse_diagonal = false;
      } else {
        radius /= decrease_factor;
        decrease_factor *= 2;
      }
      ++sum.iterations;
    }
    if (sum.termination == TinyLmSummary::Termination::kConvergence) sum.polish_steps = Polish(f, scale, x, &cur);
    sum.final_cost = cur.cost;
    if (last) *last = cur;
    return sum;
  }

 private:
  // The undamped (Gauss-Newton) step at e and its predicted decrease; false
  // when the Hessian is singular or the step not finite.
  static bool GaussNewton(const VecD& scale, const Evaluation& e, VecD* delta, double* predicted) {
    const MatD Hs = scale.asDiagonal() * e.hessian * scale.asDiagonal();
    const Eigen::LLT<MatD> llt(Hs);
    if (llt.info() != Eigen::Success) return false;
    *delta = scale.cwiseProduct(llt.solve(-(scale.cwiseProduct(e.gradient))));
    *predicted = -(e.gradient.dot(*delta) + 0.5 * delta->dot(e.hessian * *delta));
    return delta->allFinite();
  }

  // After convergence: Gauss-Newton steps while their predicted decrease is
  // below the noise floor (and above 1e-10 of it: nothing left to gain) and
  // the cost does not rise above it, at most max_polish_steps.
  int Polish(const F& f, const VecD& scale, Parameters* x, Evaluation* cur) const {
    int k = 0;
    for (; k < o_.max_polish_steps; ++k) {
      const double floor = cur->cost_noise;
      VecD delta;
      double predicted;
      if (!GaussNewton(scale, *cur, &delta, &predicted) || !(predicted >= 1e-10 * floor && predicted <= floor)) break;
      Parameters cand;
      f.Plus(*x, delta, &cand);
      Evaluation next;
      if (!f.Evaluate(cand, &next) || next.cost > cur->cost + floor) break;
      *x = cand;
      *cur = next;
    }
    return k;
  }

  TinyLmOptions o_;
};

// The manifold part of a problem on R^D (derive from it and add Evaluate):
// Plus is addition, the norms Euclidean, GradientMaxNorm |g|_inf.
template <int D>
struct TinyLmEuclidean {
  static constexpr int kNumParameters = D;
  using Parameters = Eigen::Matrix<double, D, 1>;
  void Plus(const Parameters& x, const Parameters& delta, Parameters* out) const { *out = x + delta; }
  double Norm(const Parameters& x) const { return x.norm(); }
  double Distance(const Parameters& a, const Parameters& b) const { return (a - b).norm(); }
  double GradientMaxNorm(const Parameters&, const Parameters& g) const { return g.cwiseAbs().maxCoeff(); }
};

// A TinyLm problem from a ceres::TinySolver-style functor on R^P:
//   struct Functor {
//     static constexpr int kNumResiduals = R, kNumParameters = P;
//     // residuals[R]; jacobian (may be null): R x P, column-major (Eigen's default)
//     bool operator()(const double* parameters, double* residuals, double* jacobian) const;
//   };
// cost = 1/2 |f|^2 (no loss, cost_noise 0). The functor must outlive the problem.
template <typename Functor>
class TinyLmResiduals : public TinyLmEuclidean<Functor::kNumParameters> {
 public:
  static constexpr int R = Functor::kNumResiduals;
  static constexpr int P = Functor::kNumParameters;
  using Parameters = Eigen::Matrix<double, P, 1>;

  explicit TinyLmResiduals(const Functor& functor) : functor_(functor) {}

  bool Evaluate(const Parameters& x, TinyLmEvaluation<P>* e) const {
    Eigen::Matrix<double, R, 1> res;
    Eigen::Matrix<double, R, P> jac;
    if (!functor_(x.data(), res.data(), jac.data())) return false;
    e->cost = 0.5 * res.squaredNorm();
    e->hessian.noalias() = jac.transpose() * jac;
    e->gradient.noalias() = jac.transpose() * res;
    e->cost_noise = 0;
    return std::isfinite(e->cost) && e->hessian.allFinite() && e->gradient.allFinite();
  }

 private:
  const Functor& functor_;
};

}  // namespace lps
