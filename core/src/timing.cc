#include <lps/timing.h>
#include <lps/types.h>

#include <cmath>
#include <cstdio>

namespace lps {

double PeriodNs(double omega) { return kTwoPi / omega * 1e9; }

bool TimingToAngles(const TimingHit& h, double omega, double* theta1, double* theta2, std::string* error) {
  const double period = PeriodNs(omega);
  const int64_t dt[2] = {h.t1 - h.t0, h.t2 - h.t0};
  for (int m = 0; m < 2; ++m) {
    if (dt[m] < 0 || static_cast<double>(dt[m]) >= period) {
      if (error) {
        char buf[200];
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
  if (have_last_ && t0 > last_t0_) {
    const double k = std::round(static_cast<double>(t0 - last_t0_) / PeriodNs(nominal_));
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
  if (revs_ == 0) return nominal_;
  const double w = kTwoPi * static_cast<double>(revs_) / (static_cast<double>(t0 - run_start_) * 1e-9);
  if (std::fabs(w / nominal_ - 1.0) <= tolerance_) {
    measured_ = true;
    return w;
  }
  return nominal_;
}

}  // namespace lps
