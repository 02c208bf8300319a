// penalty_lm: Levenberg-Marquardt with penalty functions, exactly as the wMPS
// paper §III-B (Ceres).
//
// Huang et al., "Accurate 3-D Position and Orientation Method for Indoor Mobile
// Robot Navigation Based on Photoelectric Scanning", IEEE TIM 2015:
//  (a) body coordinates P_i = (x_i, y_i, z_i) of all N receivers (3N
//      unknowns) minimising eq. 25,
//        E = sum_i (F_1i^2 + F_2i^2) + M_d sum_{i<j} f_ij^2,
//      F_mi = (Rz(theta_mi) n_m) . P_i + d_m the plane residuals of eq. 24
//      (metres) and f_ij = L_ij - |P_i - P_j| the distance residuals with the
//      surveyed inter-landmark distances L_ij;
//  (b) the alignment [C T] (12 unknowns, C not forced orthogonal) minimising
//      eq. 23,
//        F = sum_i |P_i^n - C P_i - T|^2 + M_o sum_{k=1..6} h_k^2,
//      h_1..h_6 the orthogonality functions of eq. 22 (unit, mutually
//      orthogonal columns of C);
//  then C is projected onto SO(3) (nearest rotation) and T re-solved for it
//  (T = mean(P^n - C P^b), the least-squares translation for that C).
//
// Both stages are solved by ceres::Solve with Levenberg-Marquardt, analytic
// Jacobians, DENSE_QR (or DENSE_NORMAL_CHOLESKY), one thread, silent. Each
// stage is one residual block over one parameter block; the Problems are
// built once per receiver count and reused.
//
// Initial value: wMPS §III-C (eq. 26-29): exact body lines (eq. 26), ranges
// from core's non-central P3P on the best-conditioned triple, the root that
// explains every receiver best, points on the lines (eq. 28); or, with a prior
// pose (tracking or a previous chain stage), eq. 30: P_i = prior.ToBody(P_i^n)
// projected on the receiver's line. Before LM, the ranges along the lines
// are fitted to all the inter-landmark distances (Gauss-Newton, eq. 29
// generalised to N receivers; wmps::RefineRanges), so stage (a) starts with
// the plane residuals zero and the distance residuals at the noise level.
// Stage (b) starts from the seed pose.
// (wmps_seed.h, shared with linear_lsq and ipopt_so3.)
//
// The penalty factors M_d, M_o are options (the paper uses one M for both;
// it gives no value). With exact surveyed distances a large M_d makes the
// body points rigid, and the result is then the minimiser of the algebraic
// plane residuals over rigid poses, which on the reference layout sits ~13%
// above the Cramér-Rao bound in position.
//
// Caveat of the two-stage method (measured): on nearly coplanar receiver sets
// (landmarks 2-5 are almost on one line, so any of them plus one other is
// almost flat) a flat set of points can fold to first order without changing
// its distances; the fold is left to the noisy plane residuals and stage (b)
// aligns a slightly non-congruent set. Over all 4- and 5-receiver subsets of
// the reference layout at 2" the position RMSE is 1.7x the bound here against
// 0.9x for ipopt_so3 (rigid by construction), and a few poses carry a
// residual of ~50" (flagged HIGH_RESIDUAL by the pipeline).
//
// Preconditions: >= 3 receivers (paper: N(N-1)/2 + 2N >= 3N); with exactly 3
// a prior pose is needed to choose among the P3P roots (else AMBIGUOUS).
// Statuses: INVALID_INPUT, INSUFFICIENT_RECEIVERS (< 3), DEGENERATE_GEOMETRY
// (only collinear triples, or a receiver's planes do not meet in a lit
// line), AMBIGUOUS (3 receivers, no prior), NOT_CONVERGED (no initial value
// explains the receivers, Ceres reports failure or no convergence, or the
// final hit-angle residual exceeds max_residual_rad).
#pragma once

#include <lps/solver.h>

#include <memory>
#include <string>

namespace lps {

class PenaltyLm final : public Solver {
 public:
  struct Options {
    double distance_penalty = 1e6;       // M of eq. 25 (weight of the distance residuals)
    double orthogonality_penalty = 1e6;  // M of eq. 23 (weight of h_1..h_6)
    // Ceres stopping criteria (ceres::Solver::Options of the same names).
    double function_tolerance = 1e-12;
    double gradient_tolerance = 1e-14;
    double parameter_tolerance = 1e-12;
    // Per stage. From the seed a stage takes 3-5 iterations; nearly coplanar
    // subsets (a line of landmarks and one point, e.g. 3, 4, 5, 6) take ~50.
    int max_iterations = 200;
    // LM starts with damping 1 / radius on the Jacobi-scaled normal equations.
    // With M = 1e6 the curvatures differ by ~M between the distance and the
    // plane directions, and Ceres' default (1e4) damps the soft directions so
    // much that each stage takes 10-20 iterations; 1e12 starts as
    // Gauss-Newton (4 + 3 iterations from the seed; the radius shrinks on
    // any rejected step as usual).
    double initial_trust_region_radius = 1e12;
    // dense_normal_cholesky solves J^T J (6-12 unknowns) by Cholesky: 218 ->
    // 128 us per solve at 6 receivers (bench/README.md), the same poses to
    // 1e-7 of the error and the same iterations; dense_qr factors J itself
    // and is the choice if a much larger penalty M made J^T J ill-conditioned.
    std::string linear_solver = "dense_normal_cholesky";  // or dense_qr
    // Initial value (wmps_seed.h) and the final residual check.
    double collinear_sine = 0.02;
    int max_triples = 3;
    double max_residual_rad = 1e-3;

    bool IsValid(std::string* error) const;
  };

  explicit PenaltyLm(const Options& o);
  ~PenaltyLm() override;
  static std::unique_ptr<PenaltyLm> Create(const SolverOptions& so, std::string* error);
  const char* name() const override { return "penalty_lm"; }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) override;

 private:
  struct Impl;
  Options opt_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lps
