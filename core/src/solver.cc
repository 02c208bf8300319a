#include <lps/model.h>
#include <lps/solver.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace lps {

bool ValidateInput(const SolveInput& in, SolveResult* out) {
  if (!in.calib || (in.num_obs > 0 && !in.obs) || in.num_obs < 0) {
    out->Fail(SolveStatus::INVALID_INPUT, "solver input without calibration or observations");
    return false;
  }
  if (in.num_obs > kMaxReceivers) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "%d receivers in one revolution; at most %d are supported", in.num_obs,
                  kMaxReceivers);
    out->Fail(SolveStatus::INVALID_INPUT, buf);
    return false;
  }
  if (!std::isfinite(in.omega) || !(in.omega > 0)) {
    char buf[120];
    std::snprintf(buf, sizeof buf, "rotor speed omega %g rad/s is not finite and positive", in.omega);
    out->Fail(SolveStatus::INVALID_INPUT, buf);
    return false;
  }
  for (int i = 0; i < in.num_obs; ++i) {
    const Observation& o = in.obs[i];
    for (int m = 0; m < 2; ++m) {
      if (!std::isfinite(o.theta[m]) || o.theta[m] < 0 || o.theta[m] >= kTwoPi) {
        char buf[160];
        std::snprintf(buf, sizeof buf, "receiver %d: hit angle %d is %g, not in [0, 2pi)", o.receiver_id, m + 1,
                      o.theta[m]);
        out->Fail(SolveStatus::INVALID_INPUT, buf);
        return false;
      }
    }
    if (!o.landmark.allFinite()) {
      char buf[120];
      std::snprintf(buf, sizeof buf, "receiver %d: landmark position is not finite", o.receiver_id);
      out->Fail(SolveStatus::INVALID_INPUT, buf);
      return false;
    }
    for (int j = 0; j < i; ++j) {
      if (in.obs[j].receiver_id == o.receiver_id) {
        char buf[120];
        std::snprintf(buf, sizeof buf, "receiver %d appears twice in one revolution", o.receiver_id);
        out->Fail(SolveStatus::INVALID_INPUT, buf);
        return false;
      }
    }
  }
  return true;
}

bool HitResiduals(const TransmitterCalibration& cal, const Pose& pose, const Observation& o, double r[2]) {
  const Vec3 pb = pose.ToBody(o.landmark);
  bool ok = true;
  for (int m = 0; m < 2; ++m) {
    // HitAngleT's theta = atan2(B, A) - acos(w) with one atan2: it is the
    // argument of (A + iB)(w - i sqrt(1 - w^2)), here scaled by rho (w rho = -k).
    const Plane& pl = cal.planes[m];
    const double A = pl.n.x() * pb.x() + pl.n.y() * pb.y();
    const double B = pl.n.x() * pb.y() - pl.n.y() * pb.x();
    const double rho2 = A * A + B * B;
    const double k = pl.n.z() * pb.z() + pl.d;
    double th;
    if (k * k < rho2) {
      const double s = std::sqrt(rho2 - k * k);
      th = std::atan2(-B * k - A * s, -A * k + B * s);
    } else {  // out of reach (|w| >= 1), as HitAngleT
      th = std::atan2(B, A);
      ok = false;
    }
    r[m] = WrapPi(o.theta[m] - th);
  }
  return ok;
}

void FinalizeResult(const SolveInput& in, SolveResult* out, const Twist* motion) {
  const TransmitterCalibration& cal = *in.calib;
  double ss = 0;
  int n = 0;
  for (int i = 0; i < in.num_obs; ++i) {
    const Observation& o = in.obs[i];
    double r[2];
    if (motion) {
      // Each hit at the pose of its own instant.
      for (int m = 0; m < 2; ++m) {
        const Pose pm = Propagate(out->pose, *motion, o.theta[m] / in.omega);
        const Vec3 pb = pm.ToBody(o.landmark);
        double th;
        HitAngleT(cal.planes[m], pb.x(), pb.y(), pb.z(), &th);
        r[m] = WrapPi(o.theta[m] - th);
      }
    } else {
      HitResiduals(cal, out->pose, o, r);
    }
    ss += r[0] * r[0] + r[1] * r[1];
    n += 2;
  }
  FinalizeResultWithResidual(in, out, n ? std::sqrt(ss / n) : 0.0);
}

void FinalizeResultWithResidual(const SolveInput& in, SolveResult* out, double rms_residual_rad) {
  Vec3 pts[64];
  const int np = std::min(in.num_obs, 64);
  for (int i = 0; i < np; ++i) pts[i] = in.obs[i].landmark;
  out->rms_residual_rad = rms_residual_rad;
  out->receivers_used = in.num_obs;
  out->has_covariance = PoseCovariance(*in.calib, out->pose, pts, np, in.calib->sigma, &out->covariance);
  if (!out->has_covariance) out->covariance.setZero();
}

}  // namespace lps
