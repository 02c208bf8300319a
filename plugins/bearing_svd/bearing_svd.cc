#include "bearing_svd.h"

#include <lps/model.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace lps {

bool BearingSvd::Options::IsValid(std::string* error) const {
  if (!(std::isnan(height_m) || std::isfinite(height_m))) return *error = "height_m must be finite", false;
  if (height_iterations < 0 || height_iterations > 10) return *error = "height_iterations must be in [0, 10]", false;
  if (!(weight_tol > 0 && weight_tol < 1)) return *error = "weight_tol must be in (0, 1)", false;
  if (max_svds < 2 || max_svds > 100) return *error = "max_svds must be in [2, 100]", false;
  if (!(degenerate_ratio >= 0 && degenerate_ratio < 1)) return *error = "degenerate_ratio must be in [0, 1)", false;
  if (!(max_position_std_m >= 0)) return *error = "max_position_std_m must be >= 0", false;
  return true;
}

std::unique_ptr<BearingSvd> BearingSvd::Create(const SolverOptions& so, std::string* error) {
  Options o;
  std::string variant = bearing::ToString(o.variant);
  if (!so.GetChoice("variant", {"initial", "bounded", "scaled", "weighted"}, &variant, error) ||
      !so.Get("height_m", &o.height_m, error) || !so.Get("height_iterations", &o.height_iterations, error) ||
      !so.Get("weight_tol", &o.weight_tol, error) || !so.Get("max_svds", &o.max_svds, error) ||
      !so.Get("degenerate_ratio", &o.degenerate_ratio, error) ||
      !so.Get("max_position_std_m", &o.max_position_std_m, error) || !so.CheckAllUsed(error))
    return nullptr;
  bearing::ParseVariant(variant, &o.variant);
  std::string e;
  if (!o.IsValid(&e)) {
    *error = so.Describe("") + ": " + e;
    return nullptr;
  }
  return std::make_unique<BearingSvd>(o);
}

namespace {

constexpr int kMax = bearing::kMaxBearings;
static_assert(kMax >= kMaxReceivers, "ValidateInput admits kMaxReceivers observations");

// Azimuth of receiver i and its sigma. With `z_b` finite the line is
// intersected with the plane z = z_b (exact); otherwise (or when that fails)
// the direction's azimuth. Returns false if sigma cannot be propagated.
bool Azimuth(const TransmitterCalibration& cal, const BodyLine& bl, double z_b, double* beta, double* sigma,
             bool* approx) {
  Vec3 P = bl.dir;
  *approx = true;
  if (std::isfinite(z_b) && std::fabs(bl.dir.z()) > 1e-9) {
    const double s = (z_b - bl.point.z()) / bl.dir.z();
    if (s > 0 && std::isfinite(s)) {
      P = bl.point + s * bl.dir;
      *approx = false;
    }
  }
  *beta = std::atan2(P.y(), P.x());
  // sigma_beta from the hit-angle sigma: d(x, y) = G^-1 dtheta at fixed z.
  const Eigen::RowVector3d g1 = HitAngleGradient(cal.planes[0], P);
  const Eigen::RowVector3d g2 = HitAngleGradient(cal.planes[1], P);
  Eigen::Matrix2d G;
  G << g1(0), g1(1), g2(0), g2(1);
  const double r2 = P.x() * P.x() + P.y() * P.y();
  const Eigen::RowVector2d db(-P.y() / r2, P.x() / r2);
  const double det = G.determinant();
  if (!(std::fabs(det) > 0) || !(r2 > 0)) return false;
  const Eigen::RowVector2d g = db * G.inverse();
  *sigma = cal.sigma * g.norm();
  return std::isfinite(*sigma) && *sigma > 0;
}

// Height of the transmitter from receiver lines, given the planar position.
// Returns the mean and the variance of the mean; false if no line gives one.
bool EstimateHeight(const BodyLine* lines, const Observation* obs, int n, double x, double y, double* h,
                    double* var_mean) {
  double sum = 0, sum2 = 0;
  int k = 0;
  for (int i = 0; i < n; ++i) {
    const double r = std::hypot(obs[i].landmark.x() - x, obs[i].landmark.y() - y);
    const Eigen::Vector2d p = lines[i].point.head<2>(), d = lines[i].dir.head<2>();
    const double a = d.squaredNorm(), b = p.dot(d), c = p.squaredNorm() - r * r;
    const double disc = b * b - a * c;
    if (!(a > 1e-18) || !(disc >= 0)) continue;
    const double s = (-b + std::sqrt(disc)) / a;
    if (!(s > 0)) continue;
    const double hi = obs[i].landmark.z() - (lines[i].point.z() + s * lines[i].dir.z());
    sum += hi;
    sum2 += hi * hi;
    ++k;
  }
  if (k == 0) return false;
  *h = sum / k;
  *var_mean = k > 1 ? std::max(0.0, (sum2 - k * (*h) * (*h)) / (k - 1)) / k : 0.0;
  return std::isfinite(*h);
}

SolveStatus MapStatus(bearing::CoreStatus s) {
  switch (s) {
    case bearing::CoreStatus::kOk: return SolveStatus::OK;
    case bearing::CoreStatus::kTooFew: return SolveStatus::INSUFFICIENT_RECEIVERS;
    case bearing::CoreStatus::kInvalid: return SolveStatus::INVALID_INPUT;
    case bearing::CoreStatus::kDegenerate: return SolveStatus::DEGENERATE_GEOMETRY;
    case bearing::CoreStatus::kNotConverged: return SolveStatus::NOT_CONVERGED;
  }
  return SolveStatus::INTERNAL_ERROR;
}

}  // namespace

SolveStatus BearingSvd::Solve(const SolveInput& in, SolveResult* out) {
  out->iterations = 0;
  out->candidates = 0;
  out->has_covariance = false;
  out->has_twist = false;
  last_ = Last();
  if (!ValidateInput(in, out)) return out->status;
  if (in.num_obs < 3) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "bearing_svd needs 3 bearings, got %d", in.num_obs);
    out->Fail(SolveStatus::INSUFFICIENT_RECEIVERS, buf);
    return out->status;
  }
  const int n = std::min(in.num_obs, kMax);
  const TransmitterCalibration& cal = *in.calib;
  BodyLine lines[kMax];
  Eigen::Vector2d L[kMax];
  double beta[kMax], sig[kMax];
  for (int i = 0; i < n; ++i) {
    if (!BodyLineFromAngles(cal, in.obs[i].theta[0], in.obs[i].theta[1], &lines[i])) {
      char buf[128];
      std::snprintf(buf, sizeof buf, "receiver %d: the two laser planes at its hit angles do not meet in a lit line",
                    in.obs[i].receiver_id);
      out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
      return out->status;
    }
    L[i] = in.obs[i].landmark.head<2>();
  }

  const bool known = std::isfinite(opt_.height_m) || cal.HasHeight();
  double h = std::isfinite(opt_.height_m) ? opt_.height_m : cal.height;
  double h_var = 0;
  last_.height_known = known;

  bearing::CoreOptions co;
  co.variant = opt_.variant;
  co.weight_tol = opt_.weight_tol;
  co.max_svds = opt_.max_svds;
  co.degenerate_ratio = opt_.degenerate_ratio;
  bearing::CoreResult& cr = last_.core;

  // Height unknown: round 0 uses direction azimuths, later rounds exact
  // azimuths at the height estimated from the previous round, until the height
  // changes by less than 1e-10 m or height_iterations re-solves were made.
  const int rounds = known ? 1 : 1 + opt_.height_iterations;
  for (int round = 0; round < rounds; ++round) {
    const bool use_h = known || round > 0;
    last_.approx = 0;
    for (int i = 0; i < n; ++i) {
      bool approx;
      const double zb = use_h ? in.obs[i].landmark.z() - h : TransmitterCalibration::kNaN();
      if (!Azimuth(cal, lines[i], zb, &beta[i], &sig[i], &approx)) {
        char buf[128];
        std::snprintf(buf, sizeof buf, "receiver %d: azimuth sigma cannot be propagated (degenerate planes)",
                      in.obs[i].receiver_id);
        out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
        return out->status;
      }
      last_.approx += approx;
    }
    const bearing::CoreStatus cs = bearing::SolvePlanar(L, beta, sig, n, co, &cr);
    out->iterations += cr.svds;
    if (cs != bearing::CoreStatus::kOk) {
      char buf[200];
      SolveStatus st = MapStatus(cs);
      Eigen::Matrix3d c;
      if (cs == bearing::CoreStatus::kDegenerate) {
        std::snprintf(buf, sizeof buf,
                      "bearings nearly consistent with a circle of positions (the robot on the circle through the "
                      "landmarks): sv2/sv_max %.3g < %.3g",
                      cr.cond_ratio, co.degenerate_ratio);
      } else if (cs == bearing::CoreStatus::kNotConverged &&
                 (!bearing::PlanarCovariance(cr.pose, L, sig, n, &c) ||
                  (opt_.max_position_std_m > 0 && !(std::sqrt(c(0, 0) + c(1, 1)) <= opt_.max_position_std_m)))) {
        // Weights that do not settle near the ambiguity circle: report the geometry.
        st = SolveStatus::DEGENERATE_GEOMETRY;
        std::snprintf(buf, sizeof buf,
                      "weighted iteration did not settle in %d eigen-solves and the bearing Jacobian is (nearly) "
                      "singular: robot near the circle through the landmarks",
                      cr.svds);
      } else {
        std::snprintf(buf, sizeof buf, "bearing solve: %s (%d eigen-solves)", bearing::ToString(cs), cr.svds);
      }
      out->Fail(st, buf);
      return out->status;
    }
    if (!known) {
      const double h_prev = h;
      if (!EstimateHeight(lines, in.obs, n, cr.pose.x, cr.pose.y, &h, &h_var)) {
        out->Fail(SolveStatus::DEGENERATE_GEOMETRY, "height cannot be estimated from the receivers' elevations");
        return out->status;
      }
      if (round > 0 && std::fabs(h - h_prev) < 1e-10) break;
    }
  }
  last_.height = h;

  Eigen::Matrix3d c3;
  if (!bearing::PlanarCovariance(cr.pose, L, sig, n, &c3)) {
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY, "bearing Jacobian is singular (robot on the landmarks' circle)");
    return out->status;
  }
  const double pos_std = std::sqrt(c3(0, 0) + c3(1, 1));
  if (opt_.max_position_std_m > 0 && !(pos_std <= opt_.max_position_std_m)) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "predicted position std %.3g m > max_position_std_m %.3g (robot near the circle through the "
                  "landmarks)",
                  pos_std, opt_.max_position_std_m);
    out->Fail(SolveStatus::DEGENERATE_GEOMETRY, buf);
    return out->status;
  }

  out->pose.C = Eigen::AngleAxisd(cr.pose.theta, Vec3::UnitZ()).toRotationMatrix();
  out->pose.T = Vec3(cr.pose.x, cr.pose.y, h);
  out->covariance.setZero();
  const int idx[3] = {0, 1, 5};
  for (int a = 0; a < 3; ++a)
    for (int b = 0; b < 3; ++b) out->covariance(idx[a], idx[b]) = c3(a, b);
  out->covariance(2, 2) = known ? 0.0 : h_var;
  out->has_covariance = true;

  // Residual: the azimuth misfits, each scaled to hit-angle units by
  // sigma / sigma_beta_i, RMS over the receivers. (The raw hit-angle residual
  // would also carry the elevation information this solver does not use: at
  // the reference layout a planar pose within its covariance has hit-angle
  // residuals of ~10 sigma, and every revolution would be flagged.) A tilted
  // transmitter or a wrong height still shows: its azimuths do not fit.
  double ss = 0;
  for (int i = 0; i < n; ++i) {
    const double e = WrapPi(beta[i] - bearing::PredictBearing(cr.pose, L[i])) * (cal.sigma / sig[i]);
    ss += e * e;
  }
  out->rms_residual_rad = std::sqrt(ss / n);
  out->receivers_used = n;
  out->candidates = 1;
  out->status = SolveStatus::OK;
  out->message.clear();
  return out->status;
}

}  // namespace lps
