// Simulated recordings of a fixed-transmitter site: a body moving along a
// trajectory, seen by Lighthouse v2 stations, each hit at its exact instant
// (the rotor reaches the sensor while the body moves), with optional Gaussian
// angle noise and gyro samples. For noise-free round trips and NEES tests of
// the body tracker and the station calibration.
#pragma once

#include <lps/lh2_input.h>
#include <lps/site.h>

#include <functional>

namespace lps {

// The body's pose and twist (v in N, w about the N axes) at time t.
struct BodyMotion {
  Pose pose;
  Vec3 v = Vec3::Zero(), w = Vec3::Zero();
};
using BodyTrajectory = std::function<BodyMotion(double t)>;

struct Lh2SimOptions {
  double duration_s = 5;
  double sigma_rad = 0;   // angle noise (1 sigma); 0: exact angles
  double gyro_rate_hz = 100;
  double gyro_sigma_rad_s = 0;
  double acc_sigma = 0;  // m/s^2 per sample and axis
  unsigned seed = 1;
  // Each revolution's log time off by N(0, sigma^2), one error for all its
  // hits (a receiver that logs when it gets to a revolution).
  double revolution_time_sigma_s = 0;
  // Each station's first revolution starts at start_offset_s[k] (k: order in the site).
  std::vector<double> start_offset_s;
};

// The input the body tracker would get: revolutions whose every sweep
// reaches all the body's sensors it sees (a sensor out of a station's reach
// is left out), in time order, with the revolution's log time at its end
// plus the site's log latency (so Lh2HitTime recovers each hit's instant).
Lh2Input SimulateLh2(const SiteConfig& site, const Body& body, const BodyTrajectory& trajectory, const Lh2SimOptions& o);

// A constant twist from `p0` (exact for the body tracker's motion model).
BodyTrajectory ConstantTwist(const Pose& p0, const Vec3& v, const Vec3& w);
// A horizontal circle of radius r about `centre` at speed `speed`, the body
// yawing with its heading and rolling sinusoidally.
BodyTrajectory CircleTrajectory(const Vec3& centre, double r, double speed);

}  // namespace lps
