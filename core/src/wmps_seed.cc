// Seeds shared by the wMPS §III-B solver plugins (see lps/wmps_seed.h).
#include <lps/wmps_seed.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace lps::wmps {

bool ComputeLines(const SolveInput& in, int n, Seed* s, SolveResult* out) {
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

void RangesFromPose(const Pose& pose, const Observation* obs, Seed* s) {
  for (int i = 0; i < s->n; ++i) s->range[i] = s->lines[i].f.dot(pose.ToBody(obs[i].landmark) - s->lines[i].p);
}

bool AlignTripleRaw(const Vec3 b[3], const Vec3 n[3], Pose* pose) {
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

bool MakeSeed(const SolveInput& in, int n, const SeedOptions& opt, const char* solver, Seed* s,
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

bool RefineRanges(const Observation* obs, int max_it, double tol, Seed* s, int* iterations) {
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

bool CheckResidual(const char* solver, double max_rad, SolveResult* out) {
  if (out->rms_residual_rad <= max_rad) return true;
  char buf[200];
  std::snprintf(buf, sizeof buf,
                "%s: the solution's hit-angle residual RMS %.3g rad exceeds %.3g; a receiver may be wrong", solver,
                out->rms_residual_rad, max_rad);
  out->Fail(SolveStatus::NOT_CONVERGED, buf);
  return false;
}
}  // namespace lps::wmps
