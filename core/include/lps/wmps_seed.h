// In core so that plugins depend on core only. Shared by the wMPS §III-B
// solver plugins (linear_lsq, penalty_lm,
// ipopt_so3): the body-frame line of every receiver and the initial value of
// the receivers' body coordinates (wMPS §III-C, eq. 26-30).
//
// Header-only; each plugin compiles its own copy (plugins are built with
// hidden visibility, so the copies never meet).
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

// Receivers beyond this count in one revolution are ignored (the first kMaxObs are used).
inline constexpr int kMaxObs = 64;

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
inline bool ComputeLines(const SolveInput& in, int n, Seed* s, SolveResult* out) {
  s->n = n;
  for (int i = 0; i < n; ++i) {
    BodyLine bl;
    if (!BodyLineFromAngles(*in.calib, in.obs[i].theta[0], in.obs[i].theta[1], &bl)) {
      char buf[128];
      std::snprintf(buf, sizeof buf, "receiver %d: the two laser planes at its hit angles do not meet in a lit line",
                    in.obs[i].receiver_id);
      out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
      return false;
    }
    s->lines[i] = {bl.point, bl.dir};
  }
  return true;
}

inline void RangesFromPose(const Pose& pose, const Observation* obs, Seed* s) {
  for (int i = 0; i < s->n; ++i) s->range[i] = s->lines[i].f.dot(pose.ToBody(obs[i].landmark) - s->lines[i].p);
}

// Three-point alignment of eq. 7-13 without the projection onto SO(3):
// C = N B^-1 with B = [P1P2, P2P3, P1P2 x P2P3] in the body frame and N the
// same in N, T = mean(P^n - C P^b). The P3P roots are exact, so C is
// orthogonal to rounding and good enough to score a candidate; only the
// winner is projected (saves an SVD per candidate).
inline bool AlignTripleRaw(const Vec3 b[3], const Vec3 n[3], Pose* pose) {
  const Vec3 b12 = b[1] - b[0], b23 = b[2] - b[1], n12 = n[1] - n[0], n23 = n[2] - n[1];
  Mat3 B, N;
  B << b12, b23, b12.cross(b23);
  N << n12, n23, n12.cross(n23);
  const double det = B.determinant();
  if (!(std::fabs(det) > 1e-12)) return false;
  pose->C = N * B.inverse();
  pose->T = (n[0] + n[1] + n[2] - pose->C * (b[0] + b[1] + b[2])) / 3.0;
  return pose->C.allFinite();
}

// Lines plus initial ranges (see the file comment). `solver` names the caller
// in messages. Returns false with out->status set on failure.
inline bool MakeSeed(const SolveInput& in, int n, const SeedOptions& opt, const char* solver, Seed* s,
                     SolveResult* out) {
  if (!ComputeLines(in, n, s, out)) return false;
  s->candidates = 0;
  s->triples = 0;
  s->from_prior = false;
  if (in.prior && in.prior->C.allFinite() && in.prior->T.allFinite()) {
    // wMPS eq. 30: the previous moment's body coordinates.
    RangesFromPose(*in.prior, in.obs, s);
    bool ok = true;
    for (int i = 0; i < n; ++i) ok &= s->range[i] > 0;
    const double mis = ok ? RmsMisfit(*s, *in.prior, in.obs) : kPi;
    if (ok && mis <= opt.prior_max_misfit_rad) {
      s->pose = *in.prior;
      s->misfit = mis;
      s->from_prior = true;
      return true;
    }
    // A prior that puts a receiver behind the transmitter, or is far off, is
    // not a useful initial value: fall back to P3P (the prior still picks
    // among exact roots with three receivers).
  }

  // Rank triples by conditioning (among the first 12 receivers).
  Vec3 landmarks[kMaxObs];
  for (int i = 0; i < n; ++i) landmarks[i] = in.obs[i].landmark;
  p3p::TripleRanking rank;
  p3p::RankTriples(landmarks, n, opt.collinear_sine, opt.max_triples, &rank);
  if (rank.count == 0) {
    char buf[220];
    std::snprintf(buf, sizeof buf,
                  "%s: every receiver triple is collinear: best is receivers %d,%d,%d with smallest triangle angle "
                  "sine %.2g < %.2g",
                  solver, in.obs[rank.most_i].receiver_id, in.obs[rank.most_j].receiver_id,
                  in.obs[rank.most_k].receiver_id, rank.most_sine, opt.collinear_sine);
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
    return false;
  }

  p3p::Candidate* cands = s->cands;
  int unconverged = 0;
  const int nc = p3p::EnumerateCandidates(
      s->lines, landmarks, rank, n == 3, opt.max_misfit_rad,
      [](const Vec3 b[3], const Vec3 x[3], Pose* p) { return AlignTripleRaw(b, x, p); },
      [&](const Pose& p) { return RmsMisfit(*s, p, in.obs); }, cands, &unconverged, &s->triples);
  s->candidates = nc;
  if (nc == 0) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "%s: P3P initial value: no real solution with positive ranges (%d seeds did not converge)", solver,
                  unconverged);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return false;
  }
  int pick = 0;
  for (int c = 1; c < nc; ++c)
    if (cands[c].score < cands[pick].score) pick = c;
  if (n == 3 && in.prior) {
    // Every root fits three receivers exactly: the one nearest the prior.
    double best_d = 1e300;
    for (int c = 0; c < nc; ++c) {
      const double d = (cands[c].pose.T - in.prior->T).norm() + RotationDistance(cands[c].pose.C, in.prior->C);
      if (d < best_d) best_d = d, pick = c;
    }
  } else if (n == 3) {
    int distinct = 0;
    for (int c = 0; c < nc; ++c) distinct += (cands[c].pose.T - cands[pick].pose.T).norm() > 1e-6 || c == pick;
    if (distinct > 1) {
      char buf[200];
      std::snprintf(buf, sizeof buf,
                    "%s: %d poses fit the 3 receivers exactly; a fourth receiver or a prior pose is needed", solver,
                    distinct);
      out->Fail(SolveStatus::AMBIGUOUS, buf);
      return false;
    }
  }
  if (cands[pick].score > opt.max_misfit_rad) {
    char buf[220];
    std::snprintf(buf, sizeof buf,
                  "%s: no P3P initial value explains all %d receivers (best RMS line misfit %.3g rad > %.3g); a "
                  "receiver may be wrong",
                  solver, n, cands[pick].score, opt.max_misfit_rad);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return false;
  }
  s->pose = cands[pick].pose;
  s->pose.C = ProjectToSO3(s->pose.C);  // only the winner needs the SVD
  {
    // T re-solved for the projected C over the triple (eq. 13).
    const p3p::Triple& t = rank.best[cands[pick].triple];
    const int idx[3] = {t.i, t.j, t.k};
    Vec3 sum = Vec3::Zero();
    for (int q = 0; q < 3; ++q)
      sum += in.obs[idx[q]].landmark - s->pose.C * (s->lines[idx[q]].p + cands[pick].l[q] * s->lines[idx[q]].f);
    s->pose.T = sum / 3.0;
  }
  s->misfit = cands[pick].score;
  RangesFromPose(s->pose, in.obs, s);
  return true;
}

// Gauss-Newton on the ranges alone: all pairwise distance constraints
// |P_i - P_j| = L_ij of eq. 24 (f_m) over lambda_i, the points kept on their
// exact lines (so the plane residuals F_mi stay zero). N unknowns, N(N-1)/2
// equations; J^T J and J^T r are accumulated directly (each row has two
// non-zeros). Starts from and updates s->range. Returns false if the step
// does not fall below `tol` (metres) within `max_it` iterations or a range
// turns non-positive (s->range then holds the last iterate).
inline bool RefineRanges(const Observation* obs, int max_it, double tol, Seed* s, int* iterations) {
  using VecN = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxObs, 1>;
  using MatN = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kMaxObs, kMaxObs>;
  const int n = s->n;
  double L[kMaxObs * (kMaxObs - 1) / 2];
  {
    int k = 0;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j) L[k++] = (obs[i].landmark - obs[j].landmark).norm();
  }
  VecN lam(n), g(n), step(n);
  for (int i = 0; i < n; ++i) lam(i) = s->range[i];
  MatN H(n, n);
  Eigen::LDLT<MatN> ldlt(n);
  bool converged = false;
  int it = 0;
  for (; it < max_it && !converged; ++it) {
    H.setZero();
    g.setZero();
    Vec3 P[kMaxObs];
    for (int i = 0; i < n; ++i) P[i] = s->lines[i].p + lam(i) * s->lines[i].f;
    int k = 0;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j, ++k) {
        const Vec3 d = P[i] - P[j];
        const double r = d.norm();
        if (!(r > 0)) continue;
        const Vec3 u = d / r;
        const double e = r - L[k];
        const double ji = u.dot(s->lines[i].f), jj = -u.dot(s->lines[j].f);
        H(i, i) += ji * ji;
        H(j, j) += jj * jj;
        H(i, j) += ji * jj;
        H(j, i) += ji * jj;
        g(i) += ji * e;
        g(j) += jj * e;
      }
    ldlt.compute(H);
    if (ldlt.info() != Eigen::Success) break;
    step = ldlt.solve(g);
    if (!step.allFinite()) break;
    lam -= step;
    converged = step.lpNorm<Eigen::Infinity>() < tol;
  }
  *iterations = it;
  for (int i = 0; i < n; ++i) s->range[i] = lam(i);
  return converged && lam.minCoeff() > 0;
}

// Hit-angle RMS residual check after a solve: a pose whose residual exceeds
// `max_rad` is not returned (NOT_CONVERGED). Call after FinalizeResult.
inline bool CheckResidual(const char* solver, double max_rad, SolveResult* out) {
  if (out->rms_residual_rad <= max_rad) return true;
  char buf[200];
  std::snprintf(buf, sizeof buf,
                "%s: the solution's hit-angle residual RMS %.3g rad exceeds %.3g; a receiver may be wrong", solver,
                out->rms_residual_rad, max_rad);
  out->Fail(SolveStatus::NOT_CONVERGED, buf);
  return false;
}

}  // namespace lps::wmps
