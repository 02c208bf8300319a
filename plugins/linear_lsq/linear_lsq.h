// linear_lsq: multi-landmark linear least squares for [C T] (wMPS §III-B).
//
// Huang et al., "Accurate 3-D Position and Orientation Method for Indoor Mobile
// Robot Navigation Based on Photoelectric Scanning", IEEE TIM 2015:
//  1. body coordinates of the receivers: each lies on its exact body line
//     P_i = p_i + lambda_i f_i (eq. 26 with the offsets d_m); the ranges
//     lambda_i are found by Gauss-Newton on all pairwise distance constraints
//     f_m = L_ij - |P_i - P_j| = 0 of eq. 24 (N unknowns, N(N-1)/2 equations),
//     started from the initial value of §III-C (P3P on the best triple,
//     eq. 27-29) or from the prior pose (eq. 30) — see wmps_seed.h;
//  2. [C T] = G S^T (S S^T)^-1 (eq. 18-20), G and S the homogeneous
//     navigation and body coordinates. Computed in the equivalent centred form
//     (C_lin = sum (Pn_i - cn)(Pb_i - cb)^T [sum (Pb_i - cb)(Pb_i - cb)^T]^-1,
//     T = cn - C_lin cb), which is the same least-squares solution without the
//     5 m lever arm of the body origin in the normal matrix;
//  3. C projected onto SO(3) (nearest rotation, lps::ProjectToSO3) and the
//     translation re-solved for that rotation: T = cn - C cb.
//
// Preconditions: >= 4 receivers, not coplanar (eq. 17: |S| != 0). The
// conditioning is judged by kappa = s_min / s_max, the smallest over the
// largest singular value of the centred receiver coordinates (the landmarks
// in N; the body points are a rigid image of them); kappa below
// min_conditioning is DEGENERATE_GEOMETRY with kappa in the message. On the
// reference layout all six landmarks give kappa = 0.044; landmarks 2-5
// (almost collinear, hence almost coplanar) and 2-6 (a line and a point)
// ~1e-3.
//
// Accuracy (measured, reference layout, 2"): position RMSE ~14x the
// Cramér-Rao bound. The body points stay on the noisy lines (1.4 mm RMS per
// point), and the 12-parameter linear fit of eq. 18 on a thin layout
// amplifies that further (a rigid fit of the same points would be ~6x). Use
// it as a fast initial value, not as the final pose.
//
// Statuses: INVALID_INPUT (ValidateInput), INSUFFICIENT_RECEIVERS (< 4),
// DEGENERATE_GEOMETRY (coplanar, collinear triples only, or a receiver whose
// planes do not meet in a lit line), NOT_CONVERGED (no P3P initial value
// explains the receivers, Gauss-Newton did not converge, or the final
// hit-angle residual exceeds max_residual_rad).
//
// Hot path: fixed-capacity arrays (at most 64 receivers are used), no heap
// allocation per solve except a message on failure.
#pragma once

#include <lps/solver.h>
#include <lps/wmps_seed.h>

#include <memory>
#include <string>

namespace lps {

class LinearLsq final : public Solver {
 public:
  struct Options {
    // kappa = s_min / s_max of the centred receiver coordinates below this is
    // coplanar (DEGENERATE_GEOMETRY).
    double min_conditioning = 0.01;
    // Gauss-Newton on the ranges: iteration limit and step tolerance (m).
    int max_iterations = 20;
    // The iteration converges fast (residuals at the noise level), so the
    // error left after a step below 1e-8 m is far below 1e-10 m.
    double range_tolerance = 1e-8;
    // Initial value (wmps_seed.h): collinearity of a triple, triples tried.
    double collinear_sine = 0.02;
    int max_triples = 3;
    // A pose whose hit-angle residual RMS exceeds this (rad) is not returned.
    // Looser than the other solvers': on the thin reference layout the linear
    // fit is ~14x the Cramér-Rao bound (5 mm RMS at 2"), and its own residual
    // reaches 1.5e-3 rad at 2" noise.
    double max_residual_rad = 1e-2;

    bool IsValid(std::string* error) const;
  };

  explicit LinearLsq(const Options& o) : opt_(o) {}
  static std::unique_ptr<LinearLsq> Create(const SolverOptions& so, std::string* error);
  const char* name() const override { return "linear_lsq"; }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) override;

 private:
  Options opt_;
  wmps::Seed seed_;  // scratch reused across solves (no per-solve initialisation)
};

}  // namespace lps
