// BodyTracker: one rigid body's pose and twist from the sweep angles of
// fixed transmitters (lps/site.h, docs/bodies.md).
//
// State (error-state EKF, 12 dimensions) at the time of the last update:
// position p (N), velocity v, orientation C (body to N; error as a left
// perturbation about the N axes, C' = Exp([r]x) C, the covariance convention
// of types.h) and angular rate w (N axes). Motion model: white acceleration
// and white angular acceleration (densities q_accel, q_ang_accel).
//
// Each revolution of one transmitter is one update: every hit at its own
// instant t_h, at the pose
//   P_sensor(t_h) = Exp([w dt]x) C s + p + v dt,   dt = t_h - t_update,
// seen in the transmitter's frame q = C_tx^T (P - T_tx), predicted by
// lh2::RawAngle. Hits are gated one by one (chi^2, 1 dof) against the
// predicted innovation; the update is an iterated EKF (Gauss-Newton on the
// prior and the accepted hits). A gyro sample is an update of the body-frame
// rate C^T w.
//
// A track starts when revolutions of at least two transmitters arrive
// within init_window_s: each sensor seen by two of them is triangulated,
// the body frame fitted to those points (Kabsch), and the pose refined on
// every hit of the window (maximum likelihood, static). Its prior covariance
// covers the motion during the window. One transmitter alone keeps a track
// going but cannot start one; it determines the range to a small body
// poorly, and the covariance says so: a pose is OK only while its largest
// position 1-sigma is at most max_position_sigma_m, else
// DEGENERATE_GEOMETRY with the sigma in the message.
//
// Never throws; no allocation per update after the first revolutions.
#pragma once

#include <lps/site.h>
#include <lps/status.h>
#include <lps/types.h>

#include <Eigen/Core>

#include <string>
#include <vector>

namespace lps {

// One sweep angle of one sensor, with the instant of the hit (seconds on
// the receiver's clock).
struct AngleHit {
  int sensor = 0;
  int sweep = 0;
  double angle = 0;  // raw rotor angle (radians)
  double t = 0;
};

// The hits of one revolution of one transmitter on one body.
struct AngleRevolution {
  int transmitter = 0;
  double t = 0;  // the revolution's reference instant (seconds): the update's time
  std::vector<AngleHit> hits;
};

// An IMU sample at time t, in the IMU's frame: the gyro's rate (rad/s) and,
// when has_acc, the accelerometer's specific force (m/s^2; +g up at rest).
struct ImuSample {
  double t = 0;
  Vec3 rate = Vec3::Zero();
  Vec3 acc = Vec3::Zero();
  bool has_acc = false;
};

struct BodyEstimate {
  double t = 0;
  SolveStatus status = SolveStatus::INSUFFICIENT_RECEIVERS;
  std::string message;
  bool has_pose = false;  // a track runs: pose, twist and covariance are its state (OK or not)
  Pose pose;      // body to N at t
  Vec3 v = Vec3::Zero(), w = Vec3::Zero();
  Mat6 cov = Mat6::Zero();  // (x, y, z, rx, ry, rz), types.h
  int transmitter = 0;      // whose revolution this update was
  int hits_used = 0;
  int hits_rejected = 0;
  double nis = 0;           // normalised innovation squared of the accepted hits at the prediction
  double position_sigma_m = 0;  // largest position 1-sigma
};

struct BodyTrackerStats {
  int64_t revolutions = 0, updates = 0, starts = 0, lost = 0, gyro_updates = 0, manoeuvres = 0;
  int64_t still_updates = 0, still_rejected = 0;  // zero-velocity updates made, and refused by their gate
  int64_t hits_used = 0, hits_rejected = 0, hits_invalid = 0;
};

class BodyTracker {
 public:
  BodyTracker(const SiteConfig& site, const Body& body);

  // Updates with one revolution (t not before the last update's) and returns
  // the estimate at rev.t. A revolution of an unknown transmitter, or with
  // hits of unknown sensors or sweeps, is INVALID_INPUT for those hits
  // (counted in hits_invalid) and never disturbs the track.
  BodyEstimate AddRevolution(const AngleRevolution& rev);
  // An IMU sample (a body with an IMU): the gyro updates the rate; the
  // accelerometer, when the site uses it, drives the motion from this
  // sample on (the acceleration held until the next sample).
  void AddImu(const ImuSample& g);

  bool tracking() const { return tracking_; }
  const BodyTrackerStats& stats() const { return stats_; }
  void Reset();

  // Predicted raw angle of a hit for a body at `pose` (the measurement model
  // above at dt = 0), and whether the transmitter reaches that sensor.
  static bool PredictAngle(const FixedTransmitter& tx, const Vec3& sensor_nav, int sweep, double* angle);

 private:
  static constexpr int kN = 15;
  using VecN = Eigen::Matrix<double, kN, 1>;
  using MatN = Eigen::Matrix<double, kN, kN>;
  struct State {
    Vec3 p = Vec3::Zero(), v = Vec3::Zero(), w = Vec3::Zero();
    Mat3 C = Mat3::Identity();
    Vec3 ba = Vec3::Zero();  // accelerometer bias (IMU frame)
  };

  void Predict(double t);
  bool TryStart(const AngleRevolution& rev, BodyEstimate* out);
  bool Update(const AngleRevolution& rev, BodyEstimate* out);
  void Fill(const AngleRevolution& rev, BodyEstimate* out) const;
  // Residual and Jacobian (1 x 15) of one hit at the state x (time t_).
  // dtheta_dt (optional): the angle's rate at the hit, through the sensor's
  // velocity there.
  bool HitRow(const State& x, const FixedTransmitter& tx, const AngleHit& h, double* r, Eigen::Matrix<double, 1, kN>* H,
              double* dtheta_dt = nullptr) const;
  bool UseAcc() const { return body_.imu.present && body_.imu.use_accelerometer && have_acc_; }
  static State Plus(const State& x, const VecN& d);
  // A hit's variance without the revolution's shared timing error: the
  // angle noise and its own timing jitter at angle rate `rate` (rad/s).
  double OwnVariance(const FixedTransmitter& tx, double rate) const;
  // The same with the shared timing error: one hit's whole variance.
  double HitVariance(const FixedTransmitter& tx, double rate) const;

  const SiteConfig* site_;
  Body body_;
  BodyTrackerOptions o_;
  bool tracking_ = false;
  double t_ = 0;
  State x_;
  MatN P_ = MatN::Identity();
  int bad_in_row_ = 0;
  bool have_acc_ = false;
  Vec3 acc_ = Vec3::Zero();  // the latest specific force (IMU frame)
  // Standing still: the IMU samples of the last still_window_s (a ring).
  bool Still(const ImuSample& g);
  void ZeroVelocityUpdate();
  static constexpr int kStillRing = 64;
  ImuSample still_ring_[kStillRing];
  int still_count_ = 0, still_head_ = 0;
  bool still_ = false;  // the IMU's latest verdict
  std::vector<AngleRevolution> window_;  // recent revolutions while no track runs
  std::vector<int> accepted_;             // scratch
  BodyTrackerStats stats_;
};

// The instant of a Lighthouse v2 hit: the revolution that produced the angle
// ended `latency` before `t_log` (its log time), and sweep m passes angle
// alpha at start + (sweep_phase[m] + alpha) / omega.
double Lh2HitTime(const FixedTransmitter& tx, double t_log, double latency, int sweep, double angle);

}  // namespace lps
