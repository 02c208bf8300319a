// Timings (integer nanoseconds of the receiver hub's clock) to hit angles,
// docs/model.md "Timing to angle".
#pragma once

#include <lps/types.h>

#include <cstdint>
#include <string>

namespace lps {

// One receiver's report for one revolution of one transmitter.
struct TimingHit {
  int receiver_id = 0;
  int64_t t0 = 0;  // strobe, ns
  int64_t t1 = 0;  // plane 1, ns
  int64_t t2 = 0;  // plane 2, ns
};

// A gyro sample: hub time (ns, the clock of t0) and body-frame angular rate
// (rad/s). lps_solve --gyro, lps_sim --gyro, the node's rate topic.
struct TimedRate {
  int64_t t_ns = 0;
  Vec3 w = Vec3::Zero();
};

// A gyro sample every input path accepts (CSV, the node's rate topic): t_ns
// in [0, kMaxHubTimeNs] (4e18 ns, the year 2096) and every component finite
// and at most kMaxGyroRate rad/s in magnitude. Otherwise false and, in *why,
// what is wrong (the field named).
constexpr int64_t kMaxHubTimeNs = 4000000000000000000LL;
constexpr double kMaxGyroRate = 100;
bool CheckRateSample(const TimedRate& r, std::string* why);

// Rotor period in nanoseconds (not rounded) for speed omega (rad/s).
double PeriodNs(double omega);

// theta_m = omega (t_m - t0) with 0 <= t_m - t0 < period. Returns false, and a
// message naming the offending time, when t_m < t0 or t_m >= t0 + period.
bool TimingToAngles(const TimingHit& hit, double omega, double* theta1, double* theta2, std::string* error);

// Speed of one transmitter measured from its strobes. Over a run of
// consecutive revolutions (gaps of up to three missed strobes allowed) the
// speed is 2 pi K / (t0 - t0_first), K revolutions since the run began, so
// the nanosecond rounding of single periods averages out. The measured value
// is used when within `tolerance` (relative) of nominal; otherwise, and for
// the first strobe of a run, the nominal speed is returned.
class OmegaEstimator {
 public:
  OmegaEstimator(double nominal, double tolerance) : nominal_(nominal), tolerance_(tolerance) {}
  // Feeds the strobe time of a revolution; returns the speed to use for it.
  double Update(int64_t t0);
  double nominal() const { return nominal_; }
  bool measured() const { return measured_; }
  void Reset() { have_last_ = false; measured_ = false; revs_ = 0; }

 private:
  double nominal_, tolerance_;
  int64_t last_t0_ = 0, run_start_ = 0;
  int64_t revs_ = 0;
  bool have_last_ = false;
  bool measured_ = false;
};

}  // namespace lps
