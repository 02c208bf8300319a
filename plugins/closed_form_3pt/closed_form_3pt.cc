#include "closed_form_3pt.h"

#include <lps/p3p.h>

#include <lps/alignment.h>
#include <lps/model.h>
#include <lps/solver_plugin.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

namespace lps {

bool ClosedForm3pt::Options::IsValid(std::string* error) const {
  if (!(collinear_sine > 0 && collinear_sine < 1)) return *error = "collinear_sine must be in (0, 1)", false;
  if (max_triples < 1) return *error = "max_triples must be >= 1", false;
  if (!(max_residual_rad > 0)) return *error = "max_residual_rad must be > 0", false;
  if (!(tie_factor >= 1)) return *error = "tie_factor must be >= 1", false;
  return true;
}

std::unique_ptr<ClosedForm3pt> ClosedForm3pt::Create(const SolverOptions& so, std::string* error) {
  Options o;
  if (!so.Get("collinear_sine", &o.collinear_sine, error) || !so.Get("use_twist", &o.use_twist, error) || !so.Get("max_triples", &o.max_triples, error) ||
      !so.Get("max_residual_rad", &o.max_residual_rad, error) || !so.Get("tie_factor", &o.tie_factor, error) ||
      !so.CheckAllUsed(error))
    return nullptr;
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  return std::make_unique<ClosedForm3pt>(o);
}

namespace {

constexpr int kMaxObs = kMaxReceivers;  // ValidateInput refuses more

// RMS hit-angle residual of a candidate. Stops early once the RMS must exceed
// `cutoff` and returns the partial value, a lower bound above the cutoff.
double RmsResidual(const TransmitterCalibration& cal, const Pose& p, const Observation* obs, int n, double cutoff) {
  const double limit = cutoff * cutoff * (2 * n);
  double ss = 0;
  for (int i = 0; i < n; ++i) {
    double r[2];
    if (!HitResiduals(cal, p, obs[i], r)) return 1e9;  // out of reach: cannot be the pose
    ss += r[0] * r[0] + r[1] * r[1];
    if (ss > limit) break;
  }
  return std::sqrt(ss / (2 * n));
}

// Residual with each hit at the pose of its own instant under in.twist.
double RmsResidualMoving(const SolveInput& in, const Pose& p, double cutoff) {
  const double limit = cutoff * cutoff * (2 * in.num_obs);
  double ss = 0;
  for (int i = 0; i < in.num_obs; ++i) {
    if (ss > limit) break;
    const Observation& o = in.obs[i];
    for (int m = 0; m < 2; ++m) {
      const Vec3 pb = Propagate(p, *in.twist, o.theta[m] / in.omega).ToBody(o.landmark);
      double th;
      if (!HitAngleT(in.calib->planes[m], pb.x(), pb.y(), pb.z(), &th)) return 1e9;
      const double r = WrapPi(o.theta[m] - th);
      ss += r * r;
    }
  }
  return std::sqrt(ss / (2 * in.num_obs));
}

// The picked candidate's score is its exact residual RMS under the model
// FinalizeResult uses (scores cut short are never picked), unless it was
// out of reach (1e9): then FinalizeResult recomputes the plain residual.
void Finalize(const SolveInput& in, double score, bool moving, SolveResult* out) {
  if (score < 1e9)
    FinalizeResultWithResidual(in, out, score);
  else
    FinalizeResult(in, out, moving ? in.twist : nullptr);
}

}  // namespace

SolveStatus ClosedForm3pt::Solve(const SolveInput& in, SolveResult* out) {
  out->iterations = 0;
  out->candidates = 0;
  if (!ValidateInput(in, out)) return out->status;
  const int n = std::min(in.num_obs, kMaxObs);
  if (n < 3) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "closed_form_3pt needs 3 receivers, got %d", in.num_obs);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
    return out->status;
  }
  const TransmitterCalibration& cal = *in.calib;
  p3p::Line lines[kMaxObs];
  // With a twist from tracking (and a prior to express it in the body frame),
  // the lines are corrected for the spin-axis rotation and the translation
  // during the revolution (BodyLineFromAnglesMoving).
  const bool moving = in.twist && in.prior && opt_.use_twist;
  const double spin_rate = moving ? (in.prior->C.transpose() * in.twist->w).z() : 0.0;
  const Vec3 v_body = moving ? Vec3(in.prior->C.transpose() * in.twist->v) : Vec3::Zero();
  for (int i = 0; i < n; ++i) {
    BodyLine bl;
    const bool ok = moving ? BodyLineFromAnglesMoving(cal, in.obs[i].theta[0], in.obs[i].theta[1], in.omega,
                                                      spin_rate, v_body, &bl)
                           : BodyLineFromAngles(cal, in.obs[i].theta[0], in.obs[i].theta[1], &bl);
    if (!ok) {
      char buf[128];
      std::snprintf(buf, sizeof buf, "receiver %d: the two laser planes at its hit angles do not meet in a lit line",
                    in.obs[i].receiver_id);
      out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
      return out->status;
    }
    lines[i] = {bl.point, bl.dir};
  }

  // Rank triples by conditioning (among the first 12 receivers).
  Vec3 landmarks[kMaxObs];
  for (int i = 0; i < n; ++i) landmarks[i] = in.obs[i].landmark;
  const p3p::TripleRanking& rank = ranking_.Rank(landmarks, n, opt_.collinear_sine, opt_.max_triples);
  if (rank.count == 0) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "every receiver triple is collinear: best is receivers %d,%d,%d with smallest triangle angle "
                  "sine %.2g < %.2g",
                  in.obs[rank.most_i].receiver_id, in.obs[rank.most_j].receiver_id, in.obs[rank.most_k].receiver_id,
                  rank.most_sine, opt_.collinear_sine);
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
    return out->status;
  }

  p3p::Candidate* const cands = cands_;
  int unconverged = 0, tried = 0;
  // Scoring stops early above `cutoff`: a candidate beyond it can be neither
  // the best, nor tied with it (best x tie_factor, or 3 sigma, for the prior
  // to decide), nor "good" (max_residual_rad). Its score is then a lower bound.
  double best = std::numeric_limits<double>::infinity(), cutoff = best;
  auto score = [&](const Pose& p) {
    const double s = moving ? RmsResidualMoving(in, p, cutoff) : RmsResidual(cal, p, in.obs, n, cutoff);
    if (s < best) {
      best = s;
      cutoff = std::max({best * opt_.tie_factor, 3 * cal.sigma, opt_.max_residual_rad});
    }
    return s;
  };
  // With 3 receivers every candidate fits; with more, stop at the first
  // triple that produced a candidate explaining all receivers.
  const int nc = p3p::EnumerateCandidates(
      lines, landmarks, rank, n == 3, opt_.max_residual_rad,
      [](const Vec3 b[3], const Vec3 x[3], Pose* p) { return AlignThreePoints(b, x, p); },
      score, cands,
      &unconverged, &tried);
  out->iterations = tried;
  out->candidates = nc;
  if (nc == 0) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "P3P gave no real solution with positive ranges (%d seeds did not converge)",
                  unconverged);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }

  int pick = 0;
  for (int c = 1; c < nc; ++c)
    if (cands[c].score < cands[pick].score) pick = c;
  if (in.prior) {
    // Among candidates tied with the best residual, the one nearest the prior.
    const double tie = std::max(cands[pick].score * opt_.tie_factor, 3 * cal.sigma);
    double best_d = 1e300;
    for (int c = 0; c < nc; ++c) {
      if (cands[c].score > tie) continue;
      const double d = (cands[c].pose.T - in.prior->T).norm() + RotationDistance(cands[c].pose.C, in.prior->C);
      if (d < best_d) best_d = d, pick = c;
    }
  } else if (n == 3) {
    // Distinct candidates, all exact: nothing disambiguates them.
    int distinct = 0;
    for (int c = 0; c < nc; ++c) distinct += (cands[c].pose.T - cands[pick].pose.T).norm() > 1e-6 || c == pick;
    if (distinct > 1) {
      char buf[160];
      std::snprintf(buf, sizeof buf,
                    "%d poses fit the 3 receivers exactly; a fourth receiver or a prior pose is needed", distinct);
      out->Fail(SolveStatus::AMBIGUOUS, buf);
      return out->status;
    }
  }
  out->pose = cands[pick].pose;
  if (n > 3 && cands[pick].score > opt_.max_residual_rad) {
    // Still the best estimate there is (e.g. the first revolution of a fast
    // transmitter, before tracking gives its twist): kept, flagged, so that a
    // refinement stage can start from it.
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "no candidate explains all %d receivers (best residual RMS %.3g rad > %.3g): motion not "
                  "modelled, or a receiver is wrong",
                  n, cands[pick].score, opt_.max_residual_rad);
    Finalize(in, cands[pick].score, moving, out);
    out->Fail(SolveStatus::HIGH_RESIDUAL, buf);
    return out->status;
  }
  out->status = SolveStatus::OK;
  out->message.clear();
  Finalize(in, cands[pick].score, moving, out);
  return out->status;
}

}  // namespace lps

LPS_REGISTER_SOLVER(closed_form_3pt, "three-point closed form with exact body lines (wMPS §III-A, eq. 7-13, 26-29)",
                    lps::ClosedForm3pt, .min_receivers = 3)
