// lps::TinyLm (core/include/lps/tiny_lm.h): the fixed-size Levenberg-Marquardt
// solver on textbook problems with known minima, its statuses and options.
#include <lps/tiny_lm.h>

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>

namespace lps {
namespace {

using Termination = TinyLmSummary::Termination;

// Rosenbrock as least squares: f = (10 (y - x^2), 1 - x), minimum 0 at (1, 1).
struct Rosenbrock {
  static constexpr int kNumResiduals = 2, kNumParameters = 2;
  bool operator()(const double* x, double* r, double* J) const {
    r[0] = 10 * (x[1] - x[0] * x[0]);
    r[1] = 1 - x[0];
    if (J) {  // column-major 2 x 2
      J[0] = -20 * x[0];
      J[1] = -1;
      J[2] = 10;
      J[3] = 0;
    }
    return true;
  }
};

// y = a exp(b t) + c at 12 points, noise-free data from (a, b, c) = (2.5, -0.7, 0.3).
struct ExpFit {
  static constexpr int kNumResiduals = 12, kNumParameters = 3;
  double t[12], y[12];
  explicit ExpFit(double a, double b, double c) {
    for (int i = 0; i < 12; ++i) {
      t[i] = 0.25 * i;
      y[i] = a * std::exp(b * t[i]) + c;
    }
  }
  bool operator()(const double* p, double* r, double* J) const {
    for (int i = 0; i < 12; ++i) {
      const double e = std::exp(p[1] * t[i]);
      r[i] = p[0] * e + p[2] - y[i];
      if (J) {
        J[i] = e;
        J[12 + i] = p[0] * t[i] * e;
        J[24 + i] = 1;
      }
    }
    return true;
  }
};

TEST(TinyLm, RosenbrockFromTheClassicStart) {
  const Rosenbrock fn;
  const TinyLmResiduals<Rosenbrock> problem(fn);
  TinyLmOptions o;
  o.function_tolerance = 1e-16;
  o.gradient_tolerance = 1e-16;
  o.parameter_tolerance = 1e-16;
  o.max_num_iterations = 100;
  Eigen::Vector2d x(-1.2, 1.0);
  const TinyLmSummary s = TinyLm<TinyLmResiduals<Rosenbrock>>(o).Solve(problem, &x);
  EXPECT_EQ(s.termination, Termination::kConvergence) << s.message;
  EXPECT_NEAR(x[0], 1.0, 1e-12);
  EXPECT_NEAR(x[1], 1.0, 1e-12);
  EXPECT_LT(s.final_cost, 1e-24);
  EXPECT_NEAR(s.initial_cost, 0.5 * (4.4 * 4.4 + 2.2 * 2.2), 1e-12);  // f = (-4.4, 2.2) at the start
  EXPECT_GT(s.iterations, 1);
  EXPECT_LE(s.iterations, 101);
}

TEST(TinyLm, CurveFitRoundTripIsExact) {
  // Noise-free data: the fit returns the generating parameters to rounding,
  // from starts across the basin (fixed seed).
  const ExpFit fn(2.5, -0.7, 0.3);
  const TinyLmResiduals<ExpFit> problem(fn);
  TinyLmOptions o;
  o.function_tolerance = 1e-15;
  o.gradient_tolerance = 1e-15;
  o.parameter_tolerance = 1e-15;
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  for (int k = 0; k < 100; ++k) {
    Eigen::Vector3d x(2.5 + u(rng), -0.7 + 0.5 * u(rng), 0.3 + u(rng));
    const TinyLmSummary s = TinyLm<TinyLmResiduals<ExpFit>>(o).Solve(problem, &x);
    ASSERT_EQ(s.termination, Termination::kConvergence) << k << ": " << s.message;
    EXPECT_NEAR(x[0], 2.5, 1e-10) << k;
    EXPECT_NEAR(x[1], -0.7, 1e-10) << k;
    EXPECT_NEAR(x[2], 0.3, 1e-10) << k;
    EXPECT_LT(s.final_cost, 1e-24) << k;
    EXPECT_LE(s.final_cost, s.initial_cost);
  }
}

TEST(TinyLm, IterationLimitIsNoConvergence) {
  const Rosenbrock fn;
  const TinyLmResiduals<Rosenbrock> problem(fn);
  TinyLmOptions o;
  o.max_num_iterations = 2;
  Eigen::Vector2d x(-1.2, 1.0);
  const TinyLmSummary s = TinyLm<TinyLmResiduals<Rosenbrock>>(o).Solve(problem, &x);
  EXPECT_EQ(s.termination, Termination::kNoConvergence);
  EXPECT_STREQ(s.message, "Maximum number of iterations reached.");
  EXPECT_EQ(s.iterations, 3);  // iteration 0 and 2 steps, as Ceres counts
  EXPECT_TRUE(s.IsSolutionUsable());
}

// Not finite at the start: FAILURE, x untouched.
struct NotFinite {
  static constexpr int kNumResiduals = 1, kNumParameters = 1;
  bool operator()(const double* x, double* r, double* J) const {
    r[0] = std::log(x[0]);  // NaN for x < 0
    if (J) J[0] = 1 / x[0];
    return true;
  }
};

TEST(TinyLm, EvaluationFailureAtTheStartIsFailure) {
  const NotFinite fn;
  const TinyLmResiduals<NotFinite> problem(fn);
  Eigen::Matrix<double, 1, 1> x(-1.0);
  const TinyLmSummary s = TinyLm<TinyLmResiduals<NotFinite>>().Solve(problem, &x);
  EXPECT_EQ(s.termination, Termination::kFailure);
  EXPECT_STREQ(s.message, "Residual and Jacobian evaluation failed.");
  EXPECT_EQ(s.iterations, 0);
  EXPECT_EQ(x[0], -1.0);
  EXPECT_FALSE(s.IsSolutionUsable());
}

// A zero Jacobian: the gradient is zero, so the start is the solution.
struct Flat {
  static constexpr int kNumResiduals = 1, kNumParameters = 1;
  bool operator()(const double*, double* r, double* J) const {
    r[0] = 1;
    if (J) J[0] = 0;
    return true;
  }
};

// A gradient so large against the curvature that every LM step overflows
// (not finite): each is an invalid step, and after
// max_num_consecutive_invalid_steps of them the solve fails.
struct Overflowing : TinyLmEuclidean<1> {
  bool Evaluate(const Parameters&, TinyLmEvaluation<1>* e) const {
    e->cost = 1;
    e->hessian(0, 0) = 1e-300;
    e->gradient(0) = 1e300;
    return true;
  }
};

TEST(TinyLm, ConsecutiveInvalidStepsAreFailure) {
  const Overflowing problem;
  TinyLmOptions o;
  o.max_num_consecutive_invalid_steps = 3;
  Eigen::Matrix<double, 1, 1> x(0.0);
  const TinyLmSummary s = TinyLm<Overflowing>(o).Solve(problem, &x);
  EXPECT_EQ(s.termination, Termination::kFailure);
  EXPECT_NE(std::string(s.message).find("consecutive invalid steps"), std::string::npos) << s.message;
  EXPECT_EQ(s.iterations, 3);  // iteration 0 and 2 invalid steps before the third
  EXPECT_EQ(x[0], 0.0);
}

TEST(TinyLm, ZeroGradientAtTheStartConverges) {
  const Flat fn;
  const TinyLmResiduals<Flat> problem(fn);
  Eigen::Matrix<double, 1, 1> x(0.0);
  const TinyLmSummary s = TinyLm<TinyLmResiduals<Flat>>().Solve(problem, &x);
  EXPECT_EQ(s.termination, Termination::kConvergence);
  EXPECT_STREQ(s.message, "Gradient tolerance reached.");
  EXPECT_EQ(s.iterations, 1);
  EXPECT_EQ(s.final_cost, 0.5);
}

// The curve fit on noisy data with the cost's rounding noise reported: the
// noise-floor stop and the polish reach the least-squares solution (the
// normal equations' solution, computed directly) to ~1e-12.
struct NoisyExpFit : TinyLmEuclidean<3> {
  ExpFit fit{2.5, -0.7, 0.3};
  NoisyExpFit() {
    std::mt19937_64 rng(7);
    std::normal_distribution<double> g(0, 1e-3);
    for (double& y : fit.y) y += g(rng);
  }
  bool Evaluate(const Parameters& x, TinyLmEvaluation<3>* e) const {
    Eigen::Matrix<double, 12, 1> r;
    Eigen::Matrix<double, 12, 3> J;
    fit(x.data(), r.data(), J.data());
    e->cost = 0.5 * r.squaredNorm();
    e->hessian = J.transpose() * J;
    e->gradient = J.transpose() * r;
    e->cost_noise = 4 * std::numeric_limits<double>::epsilon() * r.cwiseAbs().sum();
    return std::isfinite(e->cost);
  }
};

TEST(TinyLm, NoiseFloorStopAndPolishReachTheStationaryPoint) {
  const NoisyExpFit problem;
  TinyLmOptions o;
  o.function_tolerance = 1e-30;  // only the noise floor (or the gradient) can stop it
  o.parameter_tolerance = 1e-30;
  o.gradient_tolerance = 1e-30;
  o.stop_at_noise_floor = true;
  o.max_polish_steps = 3;
  Eigen::Vector3d x(2.0, -0.5, 0.0);
  TinyLmEvaluation<3> last;
  const TinyLmSummary s = TinyLm<NoisyExpFit>(o).Solve(problem, &x, &last);
  ASSERT_EQ(s.termination, Termination::kConvergence) << s.message;
  std::printf("noise floor: %s, %d iterations, %d polish steps, |g| %.3g\n", s.message, s.iterations, s.polish_steps,
              last.gradient.cwiseAbs().maxCoeff());
  EXPECT_LT(s.iterations, 30);
  // Stationary: the gradient is at the level of the cost's rounding.
  EXPECT_LT(last.gradient.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_NEAR(x[0], 2.5, 0.05);
  EXPECT_NEAR(x[1], -0.7, 0.05);
  EXPECT_NEAR(x[2], 0.3, 0.05);
  EXPECT_EQ(last.cost, s.final_cost);
  EXPECT_STREQ(s.message, "Cost change below its rounding noise.");
  // Without the noise floor (Ceres' loop) the same tolerances stop it only
  // once a step no longer changes x (twice the iterations here), at the same
  // point.
  o.stop_at_noise_floor = false;
  o.max_polish_steps = 0;
  Eigen::Vector3d y(2.0, -0.5, 0.0);
  TinyLmEvaluation<3> plain_last;
  const TinyLmSummary plain = TinyLm<NoisyExpFit>(o).Solve(problem, &y, &plain_last);
  std::printf("without: %s, %d iterations, |g| %.3g\n", plain.message, plain.iterations,
              plain_last.gradient.cwiseAbs().maxCoeff());
  EXPECT_GT(plain.iterations, s.iterations);
  EXPECT_NEAR((x - y).norm(), 0, 1e-9);
}

TEST(TinyLm, OptionsAreValidated) {
  std::string e;
  EXPECT_TRUE(TinyLmOptions{}.IsValid(&e));
  TinyLmOptions o;
  o.min_trust_region_radius = 0;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("min_trust_region_radius"), std::string::npos) << e;
  o = {};
  o.max_lm_diagonal = 1e-7;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("max_lm_diagonal"), std::string::npos) << e;
  o = {};
  o.function_tolerance = -1;
  EXPECT_FALSE(o.IsValid(&e));
  EXPECT_NE(e.find("function_tolerance"), std::string::npos) << e;
  o = {};
  o.max_num_consecutive_invalid_steps = 0;
  EXPECT_FALSE(o.IsValid(&e));
  o = {};
  o.min_relative_decrease = 1;
  EXPECT_FALSE(o.IsValid(&e));
  o = {};
  o.max_polish_steps = -1;
  EXPECT_FALSE(o.IsValid(&e));
}

}  // namespace
}  // namespace lps
