#include <lps/timing.h>
#include <lps/types.h>

#include <cmath>
#include <cstdio>

namespace lps {

double PeriodNs(double omega) { return kTwoPi / omega * 1e9; }

bool TimingToAngles(const TimingHit& h, double omega, double* theta1, double* theta2, std::string* error) {
  // omega divides here and in the solvers: finite and > 0, or no angles.
  if (!(std::isfinite(omega) && omega > 0)) {
    if (error) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "receiver %d: rotor speed %g rad/s is not finite and > 0", h.receiver_id, omega);
      *error = buf;
    }
    return false;
  }
  const double period = PeriodNs(omega);
  const int64_t tm[2] = {h.t1, h.t2};
  int64_t dt[2] = {0, 0};
  for (int m = 0; m < 2; ++m) {
    // t_m - t0 of arbitrary (CSV, wire) int64 values: an overflow is out of range, not UB.
    const bool overflow = __builtin_sub_overflow(tm[m], h.t0, &dt[m]);
    if (overflow || dt[m] < 0 || static_cast<double>(dt[m]) >= period) {
      if (error) {
        char buf[200];
        if (overflow)
          std::snprintf(buf, sizeof buf, "receiver %d: t%d - t0 overflows (t%d = %lld ns, t0 = %lld ns)",
                        h.receiver_id, m + 1, m + 1, static_cast<long long>(tm[m]), static_cast<long long>(h.t0));
        else
          std::snprintf(buf, sizeof buf, "receiver %d: t%d - t0 = %lld ns outside [0, %.0f) ns", h.receiver_id, m + 1,
                        static_cast<long long>(dt[m]), period);
        *error = buf;
      }
      return false;
    }
  }
  *theta1 = omega * static_cast<double>(dt[0]) * 1e-9;
  *theta2 = omega * static_cast<double>(dt[1]) * 1e-9;
  return true;
}

double OmegaEstimator::Update(int64_t t0) {
  measured_ = false;
  bool continues = false;
  int64_t step = 0;
  if (have_last_ && t0 > last_t0_ && !__builtin_sub_overflow(t0, last_t0_, &step)) {
    const double k = std::round(static_cast<double>(step) / PeriodNs(nominal_));
    if (k >= 1 && k <= 4) {
      revs_ += static_cast<int64_t>(k);
      continues = true;
    }
  }
  if (!continues) {
    run_start_ = t0;
    revs_ = 0;
  }
  last_t0_ = t0;
  have_last_ = true;
  int64_t span = 0;
  if (revs_ == 0 || __builtin_sub_overflow(t0, run_start_, &span) || span <= 0) return nominal_;
  const double w = kTwoPi * static_cast<double>(revs_) / (static_cast<double>(span) * 1e-9);
  if (std::isfinite(w) && w > 0 && std::fabs(w / nominal_ - 1.0) <= tolerance_) {
    measured_ = true;
    return w;
  }
  return nominal_;
}

bool CheckRateSample(const TimedRate& r, std::string* why) {
  if (r.t_ns < 0 || r.t_ns > kMaxHubTimeNs) {
    if (why) *why = "t_ns " + std::to_string(r.t_ns) + " outside the hub time range [0, 4e18]";
    return false;
  }
  static const char* axis[3] = {"wx", "wy", "wz"};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(r.w[i])) {
      if (why) *why = std::string(axis[i]) + " is not finite";
      return false;
    }
    if (std::fabs(r.w[i]) > kMaxGyroRate) {
      if (why) *why = std::string(axis[i]) + " " + std::to_string(r.w[i]) + " rad/s is above 100 rad/s";
      return false;
    }
  }
  return true;
}

}  // namespace lps
