// In core so that plugins depend on core only. Shared by the wMPS §III-B
// solver plugins (linear_lsq, penalty_lm,
// ipopt_so3): the body-frame line of every receiver and the initial value of
// the receivers' body coordinates (wMPS §III-C, eq. 26-30).
//
// Declarations here, definitions in core/src/wmps_seed.cc (lps_core); the two
// tiny misfit helpers stay inline.
//
//  - Lines (eq. 26, exact with the offsets d_m): P_i = p_i + lambda_i f_i.
//  - Initial ranges lambda_i:
//      with a prior pose (eq. 30, tracking or a previous chain stage):
//        lambda_i = f_i . (prior.ToBody(landmark_i) - p_i);
//      otherwise (eq. 27-29): the non-central P3P of core (lps::p3p) on the
//        best-conditioned receiver triple; each real root gives a pose by the
//        three-point alignment (eq. 7-13) and the root whose pose puts every
//        receiver closest to its line (angular misfit) wins; the ranges of all
//        receivers are then read off that pose.
//  - With exactly three receivers and no prior, several distinct roots fit
//    exactly: AMBIGUOUS (as closed_form_3pt); with a prior that is too far
//    off to start from, it still picks the nearest root.
//  - A prior is used as the initial value only when it puts every receiver in
//    front of the transmitter and within prior_max_misfit_rad of its line.
//
// No heap allocation: everything lives in fixed-capacity arrays (kMaxObs).
#pragma once

#include <lps/alignment.h>
#include <lps/model.h>
#include <lps/p3p.h>
#include <lps/solver.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace lps::wmps {

// Capacity of the fixed-size arrays: ValidateInput refuses larger revolutions.
inline constexpr int kMaxObs = kMaxReceivers;

struct SeedOptions {
  double collinear_sine = 0.02;    // a landmark triangle with a smaller smallest-angle sine is collinear
  int max_triples = 3;             // receiver triples tried, best-conditioned first
  // A seed pose whose RMS line misfit exceeds this does not explain the data.
  // Loose: a P3P pose from one triple at 2" reaches ~1e-3 rad on the other
  // receivers of the reference layout; wrong roots are off by far more.
  double max_misfit_rad = 1e-2;
  double prior_max_misfit_rad = 0.1;  // a prior pose further off than this (RMS line misfit) is not used
};

struct Seed {
  p3p::Line lines[kMaxObs];  // body line of each receiver (p, unit f)
  double range[kMaxObs];     // lambda_i, metres along f_i
  Pose pose;                 // the seed pose (prior or P3P)
  double misfit = 0;         // RMS angular misfit of the seed pose over all receivers, rad
  int n = 0;
  int candidates = 0;        // P3P candidates considered (0 with a prior)
  int triples = 0;           // P3P triples solved
  bool from_prior = false;
  // MakeSeed's P3P candidates (scratch). Kept here so that a Seed reused
  // across solves (a solver member) does not default-construct
  // kMaxCandidates poses (C = I, T = 0) on every call: about 4 KB of stores,
  // 0.5 us of a 3 us solve (perf, bench Solve/*/6).
  p3p::Candidate cands[p3p::kMaxCandidates];
};

// Misfit of receiver i's line and its landmark mapped into the body frame by
// `pose`: perpendicular distance / range, the tangent of the angle (equal to
// it for the small angles that matter; no trigonometry on the hot path).
// Large when the point is behind the transmitter.
inline double LineMisfit(const p3p::Line& l, const Pose& pose, const Vec3& landmark) {
  const Vec3 q = pose.ToBody(landmark) - l.p;
  const double along = q.dot(l.f);
  if (!(along > 0)) return kPi;
  return (q - along * l.f).norm() / along;
}

inline double RmsMisfit(const Seed& s, const Pose& pose, const Observation* obs) {
  double ss = 0;
  for (int i = 0; i < s.n; ++i) {
    const double m = LineMisfit(s.lines[i], pose, obs[i].landmark);
    ss += m * m;
  }
  return std::sqrt(ss / s.n);
}

// Body lines of the first n observations. Fails with DEGENERATE_GEOMETRY when
// a receiver's two rotated planes do not meet in a lit line.
bool ComputeLines(const SolveInput& in, int n, Seed* s, SolveResult* out);

void RangesFromPose(const Pose& pose, const Observation* obs, Seed* s);

// Three-point alignment of eq. 7-13 without the projection onto SO(3):
// C = N B^-1 with B = [P1P2, P2P3, P1P2 x P2P3] in the body frame and N the
// same in N, T = mean(P^n - C P^b). The P3P roots are exact, so C is
// orthogonal to rounding and good enough to score a candidate; only the
// winner is projected (saves an SVD per candidate).
bool AlignTripleRaw(const Vec3 b[3], const Vec3 n[3], Pose* pose);

// Lines plus initial ranges (see the file comment). `solver` names the caller
// in messages. Returns false with out->status set on failure.
bool MakeSeed(const SolveInput& in, int n, const SeedOptions& opt, const char* solver, Seed* s, SolveResult* out);

// Gauss-Newton on the ranges alone: all pairwise distance constraints
// |P_i - P_j| = L_ij of eq. 24 (f_m) over lambda_i, the points kept on their
// exact lines (so the plane residuals F_mi stay zero). N unknowns, N(N-1)/2
// equations; J^T J and J^T r are accumulated directly (each row has two
// non-zeros). Starts from and updates s->range. Returns false if the step
// does not fall below `tol` (metres) within `max_it` iterations or a range
// turns non-positive (s->range then holds the last iterate).
bool RefineRanges(const Observation* obs, int max_it, double tol, Seed* s, int* iterations);

// Hit-angle RMS residual check after a solve: a pose whose residual exceeds
// `max_rad` is not returned (NOT_CONVERGED). Call after FinalizeResult.
bool CheckResidual(const char* solver, double max_rad, SolveResult* out);

}  // namespace lps::wmps
