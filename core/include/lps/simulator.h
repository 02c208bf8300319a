// Simulator: from truth poses (single poses or a trajectory) and a seed,
// produces the timing samples a receiver hub would emit (docs/model.md).
//
// On a trajectory every hit is found at the pose of its own instant (the
// transmitter moves while the rotor turns); the truth of a revolution is the
// pose at its strobe. `freeze_pose` keeps the pose of the strobe for the whole
// revolution (static tests). Deterministic for a given seed.
#pragma once

#include <lps/calibration.h>
#include <lps/timing.h>
#include <lps/types.h>

#include <functional>
#include <random>
#include <vector>

namespace lps {

// A pose as a function of time in seconds since the start of the run.
using Trajectory = std::function<Pose(double t)>;

struct SimOptions {
  double sigma = 2 * kArcsec;   // Gaussian hit-angle noise, rad (0 = exact)
  double dropout = 0.0;         // probability that a receiver is occluded in a revolution
  // Outliers: each hit time (plane 1 and plane 2 independently) is, with this
  // probability, off by +-outlier_magnitude (rad of rotor angle, random sign)
  // on top of the noise. 0 = none (and no random numbers drawn for it, so the
  // streams of runs without outliers are unchanged).
  double outlier_probability = 0.0;
  double outlier_magnitude = 60 * kArcsec;  // 1 arc-minute
  // Hits across the strobe (moving, not frozen): a hit belongs to the latest
  // strobe at or before it, so now and then a revolution has a receiver's
  // plane twice (reported twice) or not at all (left out); see SimRevolution.
  // Off: one hit per plane, the one nearest the strobe's frozen hit angle
  // (a hit that motion carries past the end of the revolution is left out).
  // The motion scenarios (lps/motion_scenarios.h) turn it on.
  bool hits_across_strobe = false;
  bool freeze_pose = false;     // one pose per revolution (the strobe's)
  uint64_t seed = 1;
  int64_t start_ns = 1700000000000000000LL;  // hub clock at the first strobe
  // Time between the strobes of consecutive simulated revolutions; 0 = one
  // rotor period (consecutive revolutions). Independent static poses use e.g. 10 s.
  double revolution_spacing_s = 0.0;
};

struct SimRevolution {
  int transmitter_id = 0;
  int64_t sweep = 0;
  int64_t t0 = 0;
  std::vector<TimingHit> hits;  // one per visible, non-occluded receiver, ordered by receiver id
  Pose truth;                   // pose at the strobe instant
  int outliers = 0;             // hit times made outliers (SimOptions::outlier_probability)
  // Hits across the strobe (SimOptions::hits_across_strobe): a hit belongs to
  // the latest strobe at or before it, so motion can carry a receiver's hit
  // of one plane into the neighbouring revolution. A receiver with no hit of
  // a plane in this revolution is left out (counted in crossing_missing); one
  // with two hits of a plane is reported twice, one TimingHit per hit in time
  // order, the other plane's time repeated (counted in crossing_double).
  int crossing_missing = 0;
  int crossing_double = 0;
};

class Simulator {
 public:
  Simulator(const TransmitterCalibration& cal, const LandmarkMap& map, const SimOptions& opt);

  // Revolution `sweep` with its strobe at hub time t0 (ns), the pose at t
  // seconds after the strobe given by `pose_at`.
  SimRevolution Revolution(int64_t sweep, int64_t t0, const std::function<Pose(double)>& pose_at);

  // `n` revolutions of a trajectory (t = 0 at the first strobe).
  std::vector<SimRevolution> Run(const Trajectory& traj, int n);
  // One revolution per pose (frozen), spaced by opt.revolution_spacing_s.
  std::vector<SimRevolution> RunPoses(const std::vector<Pose>& poses);

  std::mt19937_64& rng() { return rng_; }

 private:
  TransmitterCalibration cal_;
  const LandmarkMap& map_;
  SimOptions opt_;
  std::mt19937_64 rng_;
};

// Noise-free hit angles of every landmark at a frozen pose (nullopt entries
// for receivers out of reach), for tests and evaluations.
struct ExactHit {
  int receiver_id;
  Vec3 landmark;
  double theta[2];
};
std::vector<ExactHit> ExactHits(const TransmitterCalibration& cal, const LandmarkMap& map, const Pose& pose);

// The sampling volume used by tests and evaluations: the region of the
// 8 m x 6 m x 2.5 m room about 5 m from the reference landmarks, as the golden
// vectors use it (x 0.5-3.75, y 0.75-5.5, z 0.4-1.9 m).
struct Volume {
  Vec3 lo{0.5, 0.75, 0.4};
  Vec3 hi{3.75, 5.5, 1.9};
};
// Random pose: uniform position in the volume, yaw anywhere, pitch and roll
// uniform within +-max_tilt.
Pose RandomPose(std::mt19937_64& rng, const Volume& vol = {}, double max_tilt = 10 * kDeg);

// A smooth moving-robot path: a circle of `radius` about `center` driven at
// `speed`, heading along the tangent with a sinusoidal weave of amplitude
// `weave` and period `weave_period`, constant pitch and roll.
struct CircleWeave {
  Vec3 center{2.2, 3.2, 1.2};
  double radius = 1.5;
  double speed = 0.2;  // m/s
  double weave = 12 * kDeg;  // with 0.2 m/s on r = 1.5 m: yaw rate up to ~20 deg/s
  double weave_period = 6.0;  // s
  double pitch = 1 * kDeg, roll = 0.5 * kDeg;
  double phase = 0;  // start angle on the circle
  Pose operator()(double t) const;
};

// The exact body-frame angular rate of a trajectory at t (s): C(t)^T w_N(t),
// w_N from a central difference of C (h = 10 us).
Vec3 BodyRate(const Trajectory& traj, double t);

struct GyroSimOptions {
  double rate_hz = 200;   // samples per second, on the grid k / rate_hz of trajectory time
  double sigma = 0.002;   // white noise per sample and axis, rad/s
  double bias = 0;        // constant bias, rad/s, along the fixed unit axis (2, -1, 2) / 3
  uint64_t seed = 1;
};
// Gyro samples of `traj` for trajectory times [t_begin_s, t_end_s); hub time
// t_ns = start_ns + t * 1e9 (the simulator's convention).
std::vector<TimedRate> SimulateGyro(const Trajectory& traj, double t_begin_s, double t_end_s, int64_t start_ns,
                                    const GyroSimOptions& o);

}  // namespace lps
