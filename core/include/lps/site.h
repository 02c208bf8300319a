// A site of fixed transmitters and tracked bodies: transmitters with known
// poses in N light receivers carried by rigid bodies, and each body's pose
// is estimated from every hit of every transmitter that sees it
// (lps/body_tracker.h, docs/bodies.md). It is the geometry of iGPS/iSpace
// networks and of Lighthouse (Vive trackers, the Crazyflie).
//
// Loaded from YAML with `geometry: fixed_transmitters` at the top
// (config/crazyflie_lh2.yaml). Every error names the file, line and field;
// unknown keys are errors.
#pragma once

#include <lps/calibration.h>
#include <lps/config.h>
#include <lps/lighthouse.h>
#include <lps/types.h>

#include <string>
#include <vector>

namespace lps {

struct FixedTransmitter {
  int id = 0;
  enum class Model {
    kLighthouse2,  // lps/lighthouse.h: two planes through the rotor axis at -+30 deg, factory terms
    kWmpsPlanes,   // lps/hit_model.h: two calibrated planes n . q + d = 0 at rotor angle 0 (wMPS, iGPS)
  };
  Model model = Model::kLighthouse2;
  // kWmpsPlanes: the planes in the transmitter's frame, and the fan's
  // elevation limits (atan2(z, hypot(x, y)) of a point in that frame).
  Plane planes[2];
  double elevation_min = -60 * kDeg, elevation_max = 60 * kDeg;
  // Station frame to N: a point q in the station frame is at C q + T.
  Pose pose;
  // How well that pose is known (1 sigma; 0: unknown). The calibration
  // (lps_calibrate --input-format cflog) writes what it determined.
  double position_sigma_m = 0;
  double rotation_sigma_rad = 0;
  lh2::StationCalibration lh2;
  // Raw angles are modelled with the factory terms; false models them as
  // an ideal station's (for angles that were corrected already).
  bool use_factory_terms = true;
  // Which of the terms: the firmware's (phase, tilt, gib) or all of them
  // (curve and ogee too), lps/lighthouse.h.
  lh2::Model angle_model = lh2::Model::kFirmware;
  double period_s = 0.02;  // rotor period
  double sigma_rad = 1e-4;  // 1-sigma error of one sweep angle, everything the model leaves out included
  // When, within the revolution, sweep m passes rotor angle 0 (radians
  // after the revolution starts): the hit of sweep m at angle alpha is at
  // start + (sweep_phase[m] + alpha) / omega. Lighthouse v2: the beam
  // offsets (120, 240 deg); wMPS: 0 for both (angles from the strobe).
  double sweep_phase[2] = {2 * kPi / 3, 4 * kPi / 3};
  int line = 0;

  double Omega() const { return kTwoPi / period_s; }
};

// An IMU rigidly mounted on a body at its origin: body-frame vectors are
// R_body_imu times the IMU's. The gyro's bias is not estimated; gyro_sigma
// covers what is left of it after the IMU's own calibration at rest. The
// accelerometer (N with +z up, gravity 9.80665 m/s^2 down) drives the
// tracker's motion model; its bias is a state, a random walk.
struct BodyImu {
  bool present = false;
  Mat3 R_body_imu = Mat3::Identity();
  double gyro_sigma_rad_s = 0.02;
  bool use_accelerometer = true;
  double acc_q = 0.05;            // m^2/s^3, white-noise density of the acceleration the accelerometer leaves out
  double acc_bias_sigma = 0.2;    // m/s^2, the bias's prior
  double acc_bias_walk = 1e-3;    // m^2/s^5, the bias's random-walk density
};

struct Body {
  int id = 0;
  std::string name;
  std::vector<Vec3> sensors;  // receiver positions in the body frame, by sensor index (metres)
  BodyImu imu;
  int line = 0;
};

// The body tracker (lps/body_tracker.h): a constant-velocity,
// constant-rate error-state EKF over hits at their own instants.
struct BodyTrackerOptions {
  double q_accel = 2.0;        // m^2/s^3, white acceleration density
  double q_ang_accel = 5.0;    // rad^2/s^3, white angular acceleration density
  double gate_probability = 0.9999;  // per-hit chi^2 gate (1 dof) against the predicted innovation
  double max_gap_s = 0.3;            // no hit for this long: the track restarts
  double max_position_sigma_m = 0.01;  // OK only when the largest position 1-sigma is at most this
  double init_window_s = 0.03;         // a track starts from revolutions of >= 2 transmitters this close in time
  double init_velocity_sigma = 3.0;    // m/s, a new track's velocity prior (it starts at 0)
  double init_rate_sigma = 10.0;       // rad/s
  int iterations = 3;                  // Gauss-Newton iterations of each update
  int min_hits = 4;                    // a revolution with fewer accepted hits does not update the track
  int lost_revolutions = 5;            // this many revolutions in a row with most hits gated: the track is lost
  // A revolution with a quarter or more of its hits gated is retried with
  // this much more uncertainty of position (m) and velocity (m/s): a
  // manoeuvre the motion model did not expect.
  double manoeuvre_position_sigma = 0.002;
  // 1-sigma error of a revolution's instant (s), one error shared by all
  // its hits: the receiver logs a revolution's angles when it gets to them,
  // not when the light hit. Each update estimates it with the pose and
  // leaves it out of the track (marginalised), so a moving body's
  // covariance carries it once per revolution, not once per hit.
  double hit_time_sigma_s = 0.004;
  // 1-sigma error of each hit's own instant (s), independent between hits,
  // on top of the revolution's: a moving body's angle noise grows with the
  // rate its angle sweeps, d theta / dt.
  double hit_time_jitter_s = 0;
  // Standing still: when the IMU's last still_window_s of samples all have
  // a rate below still_gyro_rad_s and a specific force within still_acc_m_s2
  // of g (and of each other, per axis), the body is taken as at rest: each
  // IMU sample then measures its velocity as 0 with still_velocity_sigma
  // (m/s), through the gate. 0 turns it off; it needs the accelerometer.
  double still_window_s = 0;
  double still_gyro_rad_s = 0.05;
  double still_acc_m_s2 = 0.3;
  double still_velocity_sigma = 0.002;
  // The accelerometer's process noise (m^2/s^3) while still, in place of
  // the body's imu.acc_q (which covers what the motion does to it).
  double still_acc_q = 0.05;
  // 1-sigma per axis (m) of the error no number of hits averages away: the
  // stations' calibration and the angle model's, the same from one
  // revolution to the next. Added to each published pose's position
  // covariance (not to the filter's own), so that a body at rest, whose
  // filter sigma shrinks with every hit, is not reported better than its
  // site is known.
  double position_floor_m = 0;
  double manoeuvre_velocity_sigma = 0.5;
  bool IsValid(std::string* why) const;
};

struct SiteConfig {
  std::string path;
  std::vector<FixedTransmitter> transmitters;
  std::vector<Body> bodies;
  BodyTrackerOptions tracker;
  // The log time of a revolution's angles is this long after the
  // revolution ends (the receiver's processing and logging delay).
  double log_latency_s = 0.0;

  const FixedTransmitter* FindTransmitter(int id) const {
    for (const auto& t : transmitters)
      if (t.id == id) return &t;
    return nullptr;
  }
  const Body* FindBody(int id) const {
    for (const auto& b : bodies)
      if (b.id == id) return &b;
    return nullptr;
  }
};

// True if the YAML text declares `geometry: fixed_transmitters`.
bool IsSiteConfigText(const std::string& yaml_text);
bool IsSiteConfigFile(const std::string& path);
// Parses and validates. Throws ConfigError("file:line: field: what").
SiteConfig ParseSite(const std::string& yaml_text, const std::string& name_for_messages);
SiteConfig LoadSite(const std::string& path);
// YAML of the site (the calibration writes it); ParseSite reads it back
// to the same values.
std::string SiteToYaml(const SiteConfig& site);

}  // namespace lps
