#include "linear_lsq.h"

#include <lps/wmps_seed.h>

#include <lps/alignment.h>
#include <lps/solver_plugin.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace lps {

bool LinearLsq::Options::IsValid(std::string* error) const {
  if (!(min_conditioning > 0 && min_conditioning < 1)) return *error = "min_conditioning must be in (0, 1)", false;
  if (max_iterations < 1) return *error = "max_iterations must be >= 1", false;
  if (!(range_tolerance > 0)) return *error = "range_tolerance must be > 0", false;
  if (!(collinear_sine > 0 && collinear_sine < 1)) return *error = "collinear_sine must be in (0, 1)", false;
  if (max_triples < 1 || max_triples > 8) return *error = "max_triples must be in [1, 8]", false;
  if (!(max_residual_rad > 0)) return *error = "max_residual_rad must be > 0", false;
  return true;
}

std::unique_ptr<LinearLsq> LinearLsq::Create(const SolverOptions& so, std::string* error) {
  Options o;
  if (!so.Get("min_conditioning", &o.min_conditioning, error) || !so.Get("max_iterations", &o.max_iterations, error) ||
      !so.Get("range_tolerance", &o.range_tolerance, error) || !so.Get("collinear_sine", &o.collinear_sine, error) ||
      !so.Get("max_triples", &o.max_triples, error) || !so.Get("max_residual_rad", &o.max_residual_rad, error) ||
      !so.CheckAllUsed(error))
    return nullptr;
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  return std::make_unique<LinearLsq>(o);
}

namespace {

using wmps::kMaxObs;

// kappa = s_min / s_max of the centred points (singular values of the 3 x n
// centred matrix = square roots of the scatter matrix's eigenvalues).
double Conditioning(const Observation* obs, int n) {
  Vec3 c = Vec3::Zero();
  for (int i = 0; i < n; ++i) c += obs[i].landmark;
  c /= n;
  Mat3 S = Mat3::Zero();
  for (int i = 0; i < n; ++i) {
    const Vec3 d = obs[i].landmark - c;
    S.noalias() += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Mat3> es;
  es.computeDirect(S, Eigen::EigenvaluesOnly);
  const Vec3 ev = es.eigenvalues();  // ascending
  if (!(ev(2) > 0)) return 0;
  return std::sqrt(std::max(0.0, ev(0)) / ev(2));
}

}  // namespace

SolveStatus LinearLsq::Solve(const SolveInput& in, SolveResult* out) {
  out->iterations = 0;
  out->candidates = 0;
  if (!ValidateInput(in, out)) return out->status;
  const int n = std::min(in.num_obs, kMaxObs);
  if (n < 4) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "linear_lsq needs 4 non-coplanar receivers (wMPS eq. 15-17), got %d", in.num_obs);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
    return out->status;
  }
  const double kappa = Conditioning(in.obs, n);
  if (!(kappa >= opt_.min_conditioning)) {
    char buf[220];
    std::snprintf(buf, sizeof buf,
                  "linear_lsq: the %d receivers are (nearly) coplanar: conditioning s_min/s_max of the centred "
                  "coordinates %.3g < min_conditioning %.3g (wMPS eq. 17 needs |S| != 0)",
                  n, kappa, opt_.min_conditioning);
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
    return out->status;
  }

  // Initial ranges (§III-C or eq. 30).
  wmps::SeedOptions so;
  so.collinear_sine = opt_.collinear_sine;
  so.max_triples = opt_.max_triples;
  wmps::Seed& seed = seed_;
  if (!wmps::MakeSeed(in, n, so, "linear_lsq", &seed, out)) return out->status;
  out->candidates = seed.candidates;

  // Gauss-Newton on the ranges (distance constraints of eq. 24).
  int it = 0;
  const bool converged = wmps::RefineRanges(in.obs, opt_.max_iterations, opt_.range_tolerance, &seed, &it);
  out->iterations = it;
  if (!converged) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "linear_lsq: Gauss-Newton on the receiver ranges did not converge in %d iterations (tolerance %.3g m)",
                  it, opt_.range_tolerance);
    out->Fail(SolveStatus::NOT_CONVERGED, buf);
    return out->status;
  }

  // wMPS eq. 18 in centred form, then SO(3) and the translation re-solved.
  Vec3 cb = Vec3::Zero(), cn = Vec3::Zero();
  Vec3 Pb[kMaxObs];
  for (int i = 0; i < n; ++i) {
    Pb[i] = seed.lines[i].p + seed.range[i] * seed.lines[i].f;
    cb += Pb[i];
    cn += in.obs[i].landmark;
  }
  cb /= n;
  cn /= n;
  Mat3 Sbb = Mat3::Zero(), Snb = Mat3::Zero();
  for (int i = 0; i < n; ++i) {
    const Vec3 db = Pb[i] - cb;
    Sbb.noalias() += db * db.transpose();
    Snb.noalias() += (in.obs[i].landmark - cn) * db.transpose();
  }
  Eigen::LDLT<Mat3> l3(Sbb);
  if (l3.info() != Eigen::Success || !l3.isPositive()) {
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY, "linear_lsq: S S^T of the body coordinates is singular");
    return out->status;
  }
  // C_lin = Snb Sbb^-1  <=>  Sbb C_lin^T = Snb^T.
  const Mat3 Clin = l3.solve(Snb.transpose()).transpose();
  if (!Clin.allFinite()) {
    out->Fail(SolveStatus::INTERNAL_ERROR, "linear_lsq: non-finite linear solution");
    return out->status;
  }
  out->pose.C = ProjectToSO3(Clin);
  out->pose.T = cn - out->pose.C * cb;
  out->status = SolveStatus::OK;
  out->message.clear();
  FinalizeResult(in, out);
  wmps::CheckResidual("linear_lsq", opt_.max_residual_rad, out);
  return out->status;
}

}  // namespace lps

LPS_REGISTER_SOLVER(linear_lsq,
                    "linear least squares [C T] = G S^T (S S^T)^-1 on exact body lines, projected onto SO(3) "
                    "(wMPS §III-B, eq. 15-20)",
                    lps::LinearLsq, .min_receivers = 4)
