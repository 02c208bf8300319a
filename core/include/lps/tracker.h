// Tracker: an estimator of one transmitter's trajectory over revolutions
// (docs/tracking.md).
//
// State at the strobe instant t0 of the current revolution (18 dimensions):
// position p, orientation C (error as a left perturbation about the fixed N
// axes, C' = Exp([r]x) C, the covariance convention of types.h), velocity v,
// angular rate w (N axes), linear acceleration a, angular acceleration alpha.
// Motion model: white-noise jerk (constant acceleration) with spectral
// densities q_lin_jerk and q_ang_jerk.
//
// Per revolution: predict from the previous strobe to this one, then an
// iterated EKF update (Gauss-Newton on the prior and the hits) with every hit
// as a measurement at its own instant t_m = t0 + theta_m / omega, at the pose
//   T(t_m) = p + v dt + a dt^2/2,  C(t_m) = Exp([w dt + alpha dt^2/2]x) C.
// Each hit is gated against its predicted variance H P H^T + sigma^2 (chi^2,
// 1 dof); a rejected hit is left out and counted (SolveResult::hits_rejected).
// The revolution's normalised innovation squared (the cost at the optimum)
// is tested against chi^2 with as many degrees of freedom as accepted hits;
// an implausible revolution is retried with the process noise inflated
// (a manoeuvre), and if still implausible the track is declared lost.
//
// The reported pose is the state's (p, C) at t0, its covariance the 6x6 pose
// block of the posterior, the twist (v, w). A pose is OK only once its
// covariance is tight enough (max_position_sigma_m, max_rotation_sigma_rad).
//
// Re-initialisation is the caller's (lps::Pipeline): NeedsSeed() says when
// (start-up, a gap >= max_gap_s, time going backwards, after Reset), Update()
// returns kLost when the track cannot explain the revolution, and
// Initialize() starts a new track from a single-revolution seed pose.
//
// Hot path: fixed-size Eigen matrices; the hit buffer grows only when a
// revolution has more hits than any before (reserved for 64 receivers).
// Never throws.
#pragma once

#include <lps/solver.h>
#include <lps/types.h>

#include <Eigen/Core>
#include <string>
#include <vector>

namespace lps {

struct TrackerOptions {
  // White-noise jerk spectral densities (process noise): m^2/s^5 and rad^2/s^5.
  // Larger: follows manoeuvres faster, averages fewer revolutions (noisier).
  double q_lin_jerk = 0.015;
  double q_ang_jerk = 0.015;
  // Per-hit gate: a hit whose innovation is outside this two-sided
  // probability of N(0, H P H^T + sigma^2) is rejected (0.9999 = 3.9 sigma).
  double gate_probability = 0.9999;
  // A revolution whose NIS exceeds the chi^2 quantile at this probability
  // (dof = accepted hits) is a manoeuvre or a lost track.
  double nis_probability = 0.9999;
  // With hits gated, a NIS above this quantile also tries the manoeuvre.
  double soft_nis_probability = 0.95;
  // Process-noise factor for the manoeuvre retry, tried when the NIS is
  // implausible or when at least max(manoeuvre_min_gated, 25 %) of the
  // revolution's hits were gated.
  double manoeuvre_inflation = 1000.0;
  int manoeuvre_min_gated = 3;
  // Prior probability that a revolution is a manoeuvre, for the likelihood
  // comparison of the nominal and the inflated model when the nominal NIS
  // is unlikely but not implausible. Larger: switches to the manoeuvre model
  // on weaker evidence (follows steps sooner, noisier at rest).
  double manoeuvre_prior = 0.05;
  // The acceleration-step manoeuvre: 1-sigma jump of the linear (m/s^2) and
  // angular (rad/s^2) acceleration at the strobe, tried before the full
  // inflation. Larger: explains harder steps, costs more evidence to take.
  double accel_step_sigma = 0.5;
  double ang_accel_step_sigma = 0.5;
  // Angular-rate input (SolveInput::rates): 1-sigma white noise of one gyro
  // sample per axis, rad/s, including what is left of its bias (the bias is
  // not estimated: calibrate it at rest). Smaller: the rate is trusted more.
  double gyro_sigma = 0.002;
  // A revolution this long (s) after the previous one starts a new track.
  double max_gap_s = 0.5;
  // OK only when the reported pose's per-axis 1-sigma is at most these.
  double max_position_sigma_m = 1e-3;
  double max_rotation_sigma_rad = 1e-3;
  // OK needs at least this many accepted hits in the revolution.
  int min_ok_hits = 4;
  // OK from this revolution of a track on (1 = the seeded one): the first
  // updates of a track are the least linear.
  int min_track_revolutions = 3;
  // The track is lost when more than this fraction of a revolution's hits is
  // rejected (and at least lost_min_hits hits came).
  double lost_fraction = 0.5;
  int lost_min_hits = 6;
  // A revolution in which even the best model gates max(manoeuvre_min_gated,
  // 25 %) of the hits is not explained: flagged (HIGH_RESIDUAL); this many
  // in a row and the track is lost (it follows a wrong pose with a subset of
  // the hits). Smaller: drops a wrong track sooner, and a good one in bursts
  // of outliers.
  int lost_unexplained_revolutions = 3;
  // Gauss-Newton iterations of the update, when tracking and when initialising.
  int iterations = 3;
  int init_iterations = 10;
  // Initial 1-sigma of a new track: the seed pose, and the motion (started at zero).
  double init_position_sigma_m = 0.05;
  double init_rotation_sigma_rad = 0.05;
  double init_velocity_sigma = 1.5;       // m/s
  double init_rate_sigma = 2.0;           // rad/s
  double init_accel_sigma = 2.0;          // m/s^2
  double init_ang_accel_sigma = 5.0;      // rad/s^2

  bool IsValid(std::string* error) const;
};

class Tracker {
 public:
  static constexpr int kDim = 18;
  // At most this many first revolutions of a track are fitted as a batch.
  static constexpr int kYoungRevolutions = 4;
  using Vec18 = Eigen::Matrix<double, kDim, 1>;
  using Mat18 = Eigen::Matrix<double, kDim, kDim>;
  using Row18 = Eigen::Matrix<double, 1, kDim>;

  struct State {
    Vec3 p = Vec3::Zero();
    Mat3 C = Mat3::Identity();
    Vec3 v = Vec3::Zero();
    Vec3 w = Vec3::Zero();
    Vec3 a = Vec3::Zero();
    Vec3 alpha = Vec3::Zero();
  };
  enum class Outcome { kTracked, kLost };

  // Options must be valid (IsValid); invalid values are clamped to be safe.
  explicit Tracker(const TrackerOptions& o);

  // True when the revolution at strobe time t (s) cannot continue the track:
  // no track, a gap >= max_gap_s, or t not after the last revolution.
  bool NeedsSeed(double t) const;
  // Continues the track with one revolution (in.calib, in.obs, in.omega; the
  // receivers may repeat). kTracked: *out is the revolution's result (OK or
  // a non-OK status with a message). kLost: the track is dropped (*out holds
  // why, status HIGH_RESIDUAL); the caller re-initialises on this revolution.
  Outcome Update(const SolveInput& in, double t, SolveResult* out);
  // Starts a new track at this revolution from `seed` (a single-revolution
  // pose); `seed_twist`, when given, is only the starting point of the
  // iterations (the prior motion is zero with the init sigmas).
  void Initialize(const SolveInput& in, double t, const Pose& seed, const Twist* seed_twist, SolveResult* out);
  void Reset() { initialized_ = false; }

  bool initialized() const { return initialized_; }
  const State& state() const { return x_; }
  const Mat18& covariance() const { return P_; }
  const TrackerOptions& options() const { return opt_; }

  // chi^2 quantile for k dof at probability p; exposed for tests.
  static double ChiSquareQuantile(int k, double p);
  // ChiSquareQuantile(k, p) for k = 0..128 (0 at k = 0), cached per p.
  static std::vector<double> QuantileTable(double p);

 private:
  struct Hit {
    Vec3 landmark;
    int receiver_id;
    int plane;
    int axis;      // >= 0: a gyro sample's body axis (theta is then the rate, rad/s); -1: a hit angle
    double tau;    // s after the strobe
    double theta;  // measured
    double r;      // residual at the current iterate
    double var;    // sigma^2 + within-revolution process noise
    bool accepted;
    Row18 H;
  };
  struct FuseStats {
    int accepted = 0, rejected = 0, receivers = 0, iterations = 0;  // hits (angles)
    int rate_rows = 0;  // accepted gyro rows (also in the NIS and its dof)
    double nis = 0, ss = 0;
    double nis_hits = 0;  // the NIS without the gyro rows (prior and hits)
    double nll = 0;   // -2 log marginal likelihood of the revolution (model selection)
    bool ok = false;  // the information matrix was positive definite
  };
  // Prediction of (x_, P_) by dt with the process noise scaled by `q_scale`.
  void Predict(double dt, double q_scale, State* x, Mat18* P) const;
  // Builds hits_ from the input (invalid hits skipped and counted).
  int CollectHits(const SolveInput& in, int* invalid, std::string* why);
  // Residual and Jacobian row of every hit at state x.
  void Evaluate(const TransmitterCalibration& cal, const State& x, double q_scale);
  // Iterated update of the prior (x0, P0) with hits_ into (*x, *P).
  FuseStats Fuse(const TransmitterCalibration& cal, const State& x0, const Mat18& P0, const Vec18& delta0, bool gate,
                 int max_iterations, double q_scale, State* x, Mat18* P);
  bool Implausible(const FuseStats& f) const;
  // The first revolutions of a track: a batch fit of all its hits (young_).
  Outcome UpdateYoung(const TransmitterCalibration& cal, double t, int invalid, SolveResult* out);
  // Appends the accepted hits among the first n of hits_ to young_ (absolute times).
  void KeepYoung(int n, double t);
  Mat18 InitCovariance() const;
  // Marks the accepted hit with the largest normalised residual after the fit
  // (above the gate) rejected; false when there is none.
  bool DropWorst(const Mat18& P_post);
  // Rejected hits and distinct receivers among the first n rows (angles only).
  void CountHits(int n, int* rejected, int* receivers) const;
  // Drops the track: *out HIGH_RESIDUAL with `why`, kLost.
  Outcome Lose(const char* why, int hits_rejected, SolveResult* out);
  void Report(const FuseStats& s, int invalid, const std::string& why, SolveResult* out) const;

  TrackerOptions opt_;
  double gate_chi2_ = 0;
  double manoeuvre_penalty_ = 0;  // 2 log((1 - prior) / prior)
  std::vector<double> nis_threshold_;   // by dof
  std::vector<double> soft_threshold_;  // by dof
  bool initialized_ = false;
  double t_ = 0;
  State x_;
  Mat18 P_ = Mat18::Identity();
  std::vector<Hit> hits_;
  std::vector<Hit> young_;  // the hits of a young track's revolutions, tau = absolute time
  int nyoung_ = 0;
  int nhits_ = 0;   // rows in hits_: angles, then gyro rows
  int nangle_ = 0;  // of which hit angles
  int track_revolutions_ = 0;
  int suspicious_run_ = 0;  // revolutions in a row with many hits gated
  std::string why_;
};

// Applies the error-state increment d = (dp, dr, dv, dw, da, dalpha): C' = Exp([dr]x) C.
Tracker::State BoxPlus(const Tracker::State& x, const Tracker::Vec18& d);

}  // namespace lps
