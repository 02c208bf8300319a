// ml_refine: maximum-likelihood refinement of a pose directly on the hit angles.
//
// Beyond the papers (docs/solvers.md): minimises sum_m (WrapPi(theta_m - theta_hat_m) / sigma)^2
// over SO(3) x R^3 (rotation as a unit quaternion with a left-perturbation
// update, as ceres::EigenQuaternionManifold; translation in R^3), so with
// Gaussian hit-angle noise it is the maximum-likelihood estimate and reaches
// the Cramér–Rao bound (docs/model.md "Covariance").
//
// Motion within a revolution (docs/model.md "Motion"): hit m happens at
// t_m = theta_m / omega after the strobe; under a constant twist (lps::Twist)
// the receiver's body point is C(t_m)^T (L - T(t_m)), T(t) = T0 + v t,
// C(t) = Exp([w t]x) C0. The reported pose is (C0, T0), the pose at the strobe.
//   motion: none     frozen pose (the static model; in.twist ignored)
//   motion: history  the twist of the tracking history (in.twist; zero when absent)
//   motion: joint    the yaw rate w_z (about the vertical N axis) is estimated
//                    jointly with the pose from the one revolution, starting from
//                    the history twist (whose v, w_x, w_y are kept); needs
//                    joint_min_receivers receivers, otherwise as `history`.
//                    The estimated twist is returned (has_twist) and the
//                    covariance is the pose block of the joint model's
//                    (marginalised over the rate).
//
// Files: ml_refine.cc (options, Solve, covariance), hit_model.h (the
// residuals and their derivatives), native_backend.cc, ceres_backend.cc.
//
// Starting pose: in.prior (the previous chain stage's pose, or the tracked pose).
// ml_refine depends on no other plugin: without a prior it returns INVALID_INPUT
// ("ml_refine must follow another stage ...").
//
// Preconditions: >= 3 receivers (>= 2 angles each), a start within the basin
// of the true pose (a few cm / degrees is ample). Statuses: INVALID_INPUT (no
// prior, NaN or out-of-range angles, non-finite prior), INSUFFICIENT_RECEIVERS
// (< 3), NOT_CONVERGED (solver failure, iteration limit, non-finite cost, or a
// receiver out of the fans' reach at the start), DEGENERATE_GEOMETRY (the
// information matrix at the solution is singular).
//
// Options (all optional):
//   motion: none|history|joint            (default history)
//   joint_min_receivers: int >= 4          (default 5)
//   bootstrap_min_receivers: int >= 6      (default 6) and bootstrap_residual_sigma: > 0 (default 3): with
//                                           motion history/joint and no twist given (start of tracking),
//                                           when the fit is worse than bootstrap_residual_sigma (RMS, in
//                                           sigma), the velocity and the yaw rate are estimated with the
//                                           pose (10 unknowns from 2n angles) so that tracking can start
//   derivatives: analytic|auto             (default analytic, via lps::HitAngleGradient; auto = ceres::Jet)
//   loss: none|huber|cauchy                (default none)
//   loss_scale: > 0, in units of sigma     (default 3)
//   max_iterations: >= 1                   (default 50)
//   function_tolerance, gradient_tolerance, parameter_tolerance: > 0 (Ceres' meanings, both backends)
//   backend: native|ceres                  (default native)
//
// Backends. `ceres` (ceres_backend.cc): ceres::Solve on a cached
// ceres::Problem (DENSE_QR, the quaternion on ceres::EigenQuaternionManifold).
// `native` (default, native_backend.cc): lps::TinyLm (core/include/lps/tiny_lm.h),
// the same Levenberg-Marquardt trust-region loop as Ceres 2.1 with its default
// constants (initial radius 1e4, Jacobi scaling from iteration 0, LM diagonal
// clamped to [1e-6, 1e32], min relative decrease 1e-3, 5 consecutive invalid
// steps) and the same function / gradient / parameter tolerance tests on the
// same ambient coordinates, written out on fixed-size Eigen matrices (6, 7 or
// 10 unknowns by mode): no Ceres preprocessing or program building and no
// heap allocation per solve. Its tangent is the rotation vector r of the left
// perturbation C0 -> Exp([r]x) C0 (Ceres' quaternion tangent is r / 2), dT,
// then w_z and v when free. The robust loss acts on each receiver's
// 2-residual block, applied as IRLS weights rho'(s): that is what Ceres' loss
// correction reduces to for huber and cauchy (rho'' <= 0). Two additions,
// both about the cost's rounding noise (~4e-15 rad per residual: near the
// optimum Ceres cannot measure progress and stops by chance anywhere within
// ~1e-8 - 1e-7 m of it, after ~4 iterations of wandering on 2" data): with
// loss none the loop also stops (CONVERGENCE) once even the Gauss-Newton step
// cannot lower the cost by more than that noise, and after convergence up to
// 3 Gauss-Newton steps below the noise take the result to the stationary
// point itself (not counted in `iterations`). So native needs ~6 iterations
// where Ceres needs ~9.5, and is the more precise of the two. Statuses are
// the same (NOT_CONVERGED with "ml_refine: native LM reached the iteration
// limit after N iterations ..." or "... native LM failed ..." where the Ceres
// backend says "Ceres");
// iterations are counted as Ceres' Summary::iterations (iteration 0
// included). `derivatives: auto` works with both backends: the native one
// differentiates the same templated residual (HitFunctor) with ceres::Jet
// (header-only, on the stack) instead of the analytic Jacobians.
// Measured (tests/ml_refine_test.cpp, MlRefineBackends.*): noise-free round
// trips (every mode, both derivatives) agree with Ceres and with the truth to
// ~1e-11 m / 1e-12 rad; on 2" noise the two differ by <= ~1e-8 m (3.5e-8 m
// with huber; Ceres' stopping noise, ~3e-5 of the Cramér-Rao bound) with
// the same RMSE to 6 digits. Speed (bench Solve/ml_refine/6, motion joint, 6
// receivers, same machine): native 16 us, 5.8 iterations, 0 allocations;
// ceres 70 us, 9.4 iterations, 294 allocations.
#pragma once

#include <lps/solver.h>

#include <memory>
#include <string>

namespace lps {

class MlRefine final : public Solver {
 public:
  enum class Motion { kNone, kHistory, kJoint };
  enum class Loss { kNone, kHuber, kCauchy };
  enum class Backend { kNative, kCeres };
  // "native" / "ceres"; nullptr for a value outside the enum.
  static const char* BackendName(Backend b);
  // false (and *out unchanged) for any other name.
  static bool ParseBackend(const std::string& name, Backend* out);
  struct Options {
    Motion motion = Motion::kHistory;
    int joint_min_receivers = 5;
    // motion history/joint without a twist (start-up of tracking): the
    // velocity and yaw rate are estimated with the pose from this many
    // receivers up; fewer: frozen pose.
    int bootstrap_min_receivers = 6;
    // ... when the solve with the twist as given fits worse than this (residual RMS in sigma).
    double bootstrap_residual_sigma = 3.0;
    bool analytic = true;  // measured 2.5x faster than auto with Ceres (55 vs 138 us, 6 receivers)
    Loss loss = Loss::kNone;
    double loss_scale = 3.0;  // sigma units
    int max_iterations = 50;
    double function_tolerance = 1e-14;
    double gradient_tolerance = 1e-14;
    double parameter_tolerance = 1e-12;
    Backend backend = Backend::kNative;

    bool IsValid(std::string* error) const;
  };

  explicit MlRefine(const Options& o);
  ~MlRefine() override;
  static std::unique_ptr<MlRefine> Create(const SolverOptions& so, std::string* error);
  const char* name() const override { return "ml_refine"; }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) override;

  struct Impl;

 private:
  Options opt_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lps
