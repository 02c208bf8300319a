// ipopt_so3: the wMPS least-squares pose problem with the orthogonality of
// eq. 21 as exact constraints, solved by Ipopt (C++ TNLP interface).
//
// Huang et al., "Accurate 3-D Position and Orientation Method for Indoor Mobile
// Robot Navigation Based on Photoelectric Scanning", IEEE TIM 2015, §III-B.
//
// Formulation (joint, not two-stage). penalty_lm solves eq. 25 (plane
// residuals F_mi plus M x distance residuals) for the body points and then
// eq. 23 (alignment plus M x orthogonality). Here both penalties are replaced
// by exact constraints, which merges the stages: with every distance
// constraint f_ij = 0 exact, the body points are a rigid image of the
// surveyed landmarks, P_i^b = R P_i^n + t with R = C^T, t = -C^T T, and with
// the orthogonality exact the alignment of eq. 21 is that rigid transform. So
// Ipopt solves
//     min_{R, t}  sum_i sum_m F_mi^2,   F_mi = (Rz(theta_mi) n_m) . (R P_i^n + t) + d_m
//     s.t.        R R^T - I = 0   (6 equations: eq. 22's h_1..h_6 on the
//                                  columns of C = R^T, i.e. eq. 21)
// over the 12 entries of [R t], the inverse of the paper's [C T]. In these
// variables the plane residuals are linear, so the objective is a convex
// quadratic and the constraints are quadratic: the gradient, the constraint
// Jacobian and the Hessian of the Lagrangian are exact and cheap
// (hessian_approximation = exact, eval_h implemented). This is the M -> inf
// limit of penalty_lm; on the reference layout its optimum sits ~13% above
// the Cramér-Rao bound in position.
//
// det R = +1 is not a constraint: Ipopt starts from a proper rotation (the
// seed) and det R is checked at the end (det <= 0 -> NOT_CONVERGED). The
// returned C is R^T projected onto SO(3) (it is orthogonal to Ipopt's
// tolerance) and T re-solved for it.
//
// Initial value: the seed pose of wmps_seed.h (wMPS §III-C: exact body lines,
// P3P ranges, eq. 26-29; or the prior pose, eq. 30).
//
// Ipopt output is silenced (print_level 0, sb = yes) unless `verbose`. The
// problem structure (12 variables, 6 constraints, 27 Jacobian and 78 Hessian
// non-zeros) does not depend on the receiver count, so after the first solve
// Ipopt re-optimises the same TNLP (ReOptimizeTNLP).
//
// Preconditions: >= 3 receivers; with exactly 3, a prior pose (else
// AMBIGUOUS). Statuses: INVALID_INPUT, INSUFFICIENT_RECEIVERS (< 3),
// DEGENERATE_GEOMETRY (only collinear triples, or a receiver's planes do not
// meet in a lit line), AMBIGUOUS, NOT_CONVERGED (no initial value explains
// the receivers, Ipopt did not report success, det R <= 0, or the final
// hit-angle residual exceeds max_residual_rad), INTERNAL_ERROR (Ipopt could
// not be initialised).
#pragma once

#include <lps/solver.h>

#include <memory>
#include <string>

namespace lps {

class IpoptSo3 final : public Solver {
 public:
  struct Options {
    double tol = 1e-10;        // Ipopt `tol` (scaled KKT error)
    int max_iterations = 50;   // Ipopt `max_iter`
    bool verbose = false;      // Ipopt console output (print_level 5) instead of silence
    // Initial value (wmps_seed.h) and the final residual check.
    double collinear_sine = 0.02;
    int max_triples = 3;
    double max_residual_rad = 1e-3;

    bool IsValid(std::string* error) const;
  };

  explicit IpoptSo3(const Options& o);
  ~IpoptSo3() override;
  static std::unique_ptr<IpoptSo3> Create(const SolverOptions& so, std::string* error);
  const char* name() const override { return "ipopt_so3"; }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) override;

 private:
  struct Impl;
  Options opt_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lps
