// Offline self-calibration: a bundle adjustment of a
// recording over every pose, the landmarks that are not held as surveyed and,
// optionally, the two laser planes (docs/calibration.md).
//
// Model: the hit angles of docs/model.md, each hit at its own instant t_m =
// theta_m / omega after its revolution's strobe, at the pose of a constant
// twist (lps::Propagate) from its pose block: one block per station of
// revolutions at rest (twist zero), or one per revolution of a drive (the
// tracker's twist, held). Residuals: wrapped hit-angle differences over the
// configured sigma, with a robust loss; priors on approximate landmarks with a
// stated sigma; optional known distances.
//
// Gauge: the frame and scale come from the landmarks held as surveyed (fixed,
// or approximate with a sigma prior): at least 3, not collinear. Plane 1
// defines the body frame (docs/model.md): its azimuth and offset d1 are held,
// its tilt (b, c on the unit circle, ceres::SphereManifold<2>) is estimated;
// plane 2's normal lies on ceres::SphereManifold<3> and d2 is free.
//
// Set-up errors (bad options, a missing gauge, a degenerate recording) are
// reported in CalibrationResult::status / message; nothing throws.
#pragma once

#include <lps/calibration.h>
#include <lps/config.h>
#include <lps/csv.h>
#include <lps/types.h>

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

namespace lps {

class PluginHost;

namespace calib {

// One receiver's two hits in one revolution, tied to a pose block.
struct HitObservation {
  int block = 0;          // pose block (station or revolution) index
  int revolution = 0;     // index into CalibrationInput::revolutions
  int receiver_id = 0;
  double theta[2] = {0, 0};  // measured hit angles, rad, [0, 2 pi)
  double dt[2] = {0, 0};     // hit instants after the block's reference instant, s
};

struct PoseBlock {
  Pose pose;     // starting value, at the reference instant
  // Motion over the block's revolution, held during an adjustment (zero at
  // rest; moving: refitted from the adjusted poses): T(t) = T0 + v t + a t^2 / 2,
  // C(t) = Exp(w t + alpha t^2 / 2) C0, t from the reference instant.
  Twist twist;
  Vec3 accel = Vec3::Zero(), ang_accel = Vec3::Zero();
  double t_s = 0;  // reference instant (the strobe), s from the recording's first
  int first_revolution = 0, revolutions = 0;
};

struct RevolutionInfo {
  int64_t sweep = 0;
  int line = 0;  // first CSV line
  int block = -1;
};

struct DistanceConstraint {
  int id_a = 0, id_b = 0;
  double distance = 0;  // m
  double sigma = 1e-4;  // m
};

struct CalibrationInput {
  TransmitterCalibration calib;            // starting planes, omega, sigma
  LandmarkMap landmarks;                   // starting coordinates
  std::map<int, LandmarkSurvey> survey;    // which are held (fixed / prior) or free
  std::vector<DistanceConstraint> distances;
  std::vector<PoseBlock> blocks;
  std::vector<RevolutionInfo> revolutions;
  std::vector<HitObservation> hits;
  std::string source;  // recording name, for messages
  // Landmarks of the configuration with survey: unknown (no coordinates):
  // PrepareRecording's starting point by triangulation (LocateReceiver),
  // estimated free.
  std::vector<int> located;
};

struct CalibrationOptions {
  enum class Loss { kNone, kHuber, kCauchy };
  Loss loss = Loss::kHuber;
  double loss_scale = 3.0;          // robust loss scale, in units of sigma
  double outlier_threshold = 5.0;   // |residual| / sigma above which a hit is an outlier (reported, dropped in pass 2)
  double rejected_revolution_fraction = 0.5;  // this fraction of a revolution's hits outliers: revolution rejected
  double rejected_receiver_fraction = 0.05;   // ... of a receiver's hits: receiver flagged
  // The result is refused (kModelMismatch) when more than this fraction of
  // the plane hits are outliers (after pass 1 or at the end): a robust loss
  // keeps a few bad hits from moving the estimates, not a model that misses
  // most of them.
  double max_outlier_fraction = 0.2;
  // ... or when chi^2/dof (the inlier residuals, in units of sigma, against
  // the degrees of freedom left by the poses and the calibration) exceeds
  // this. Fitting runs give 0.99-1.02 (bench/calibration/REPORT.md; its
  // spread for 10^4 residuals is +-0.014); a bias shared by many hits (a
  // motion model that misses the path) or a sigma 5 % too small gives more,
  // and covariances that are optimistic by that factor at least.
  double max_chi2_per_dof = 1.1;
  bool estimate_planes = false;
  int max_iterations = 100;              // per pass (the last); the twist passes before it: intermediate_iterations
  int intermediate_iterations = 25;
  double function_tolerance = 1e-6;     // Ceres' defaults
  double gradient_tolerance = 1e-10;
  double parameter_tolerance = 1e-8;
  enum class LinearSolver { kSparseSchur, kIterativeSchur, kDenseSchur };
  LinearSolver linear_solver = LinearSolver::kSparseSchur;  // pose blocks eliminated first
  int num_threads = 1;
  // The normalised information matrix of the calibration parameters (pose
  // blocks eliminated) must have eigenvalues above this fraction of its
  // largest; below, the recording does not determine them.
  double min_eigen_ratio = 1e-10;
  bool compute_covariance = true;   // sigma from ceres::Covariance
  bool two_pass = true;             // re-solve without the outlier hits of the first pass
  // Moving (one revolution per pose block): after an adjustment, each block's
  // motion (twist and accelerations, FitMotion) is refitted from the adjusted
  // poses of its neighbours (+-twist_window blocks within 1 s) and the
  // adjustment repeated, this many times.
  // The window trades noise for model error: a quadratic fitted over
  // +-15 revolutions (0.5 s) of the reference drive misses its turning by
  // ~0.7 arcsec per hit, a bias shared by neighbouring revolutions, which
  // made the moving landmark sigma ~1.7x optimistic (NEES 9.1 for 3);
  // +-5 with 4 refits: NEES 2.6 (reference) and 3.1 (room layout), and the
  // landmarks 2x closer (bench/calibration/REPORT.md). The first pass's
  // motion comes from the starting poses, fitted over +-15 (they scatter by up
  // to a millimetre); the refits use the adjusted ones.
  int twist_refits = 4;
  int twist_window = 5;
  // 3: cubics in time (FitMotion), 2: quadratics. The quadratic's twist
  // takes a bias from the path's jerk (j/6 * 17.8 revolutions^2 at +-5): on
  // the calibration drive tilted +-25 deg it made the landmark sigma
  // optimistic (NEES 4.8); the cubic's is unbiased (2.6), at the same NEES and
  // errors on the +-6 deg drive.
  int twist_degree = 3;
  // The refits must settle: after twist_refits, they go on until the moves
  // of the last two (in the metric of the calibration's information: 1 = one
  // sigma along the move), extrapolated geometrically, leave less than
  // refit_tolerance_sigma to go, at most max_twist_refits; else
  // kNotConverged. The calibration drive settles within 4 refits; a drive
  // without tilt in 5-6; a circle at constant tilt not at all (each refit
  // moves 0.84 x the one before, towards values several sigma off: the
  // motion held from the poses and the planes trade off on that path).
  double refit_tolerance_sigma = 0.25;
  int max_twist_refits = 12;
  std::function<void(const std::string&)> progress;  // one line per event (null: silent)

  bool IsValid(std::string* why) const;
};

enum class CalibrationStatus {
  kOk,
  kInvalidInput,            // options, empty recording, unknown ids
  kGaugeNotFixed,           // too few landmarks held as surveyed
  kInsufficientExcitation,  // the recording does not determine the parameters (one position, ...)
  kNotConverged,
  kCovarianceFailed,
  // The adjustment converged, but its residuals are not the noise: more hits
  // beyond outlier_threshold than max_outlier_fraction, or chi^2/dof above
  // max_chi2_per_dof. The motion model does not fit the path, the configured
  // sigma is too small, or the recording has systematic errors; the sigma it
  // would report are optimistic and its values may be wrong. The result
  // carries the estimates (for the report), not to be used.
  kModelMismatch,
};
const char* ToString(CalibrationStatus s);

struct LandmarkEstimate {
  int id = 0;
  // kLocated: survey: unknown, located from the recording (start = triangulated).
  enum class Role { kFixed, kPrior, kFree, kLocated } role = Role::kFixed;
  Vec3 start = Vec3::Zero(), estimate = Vec3::Zero();
  Mat3 cov = Mat3::Zero();  // m^2 (zero when fixed)
  int hits = 0, outliers = 0;
  double rms_sigma = 0;     // RMS residual of its hits, in sigma
  bool flagged = false;     // outlier fraction above rejected_receiver_fraction
};

struct PlaneEstimate {
  Plane start, estimate;
  bool estimated = false;
  Mat3 normal_cov = Mat3::Zero();  // of n (ambient, rank <= 2 / 1)
  double d_var = 0;                // m^2
  double sigma_normal = 0;         // rad: sqrt of the largest eigenvalue of normal_cov
  double sigma_d = 0;              // m
};

struct OutlierHit {
  int revolution = 0;
  int64_t sweep = 0;
  int receiver_id = 0;
  int plane = 0;  // 1 or 2
  double residual_sigma = 0;
};

struct ResidualStats {
  int hits = 0;  // plane hits (two per receiver and revolution)
  double rms_sigma = 0, median_abs_sigma = 0, max_abs_sigma = 0;
};

struct CalibrationResult {
  CalibrationStatus status = CalibrationStatus::kInvalidInput;
  std::string message;
  std::vector<LandmarkEstimate> landmarks;
  PlaneEstimate planes[2];
  std::vector<Pose> poses;  // per block
  ResidualStats initial, final_;
  std::vector<OutlierHit> outliers;
  std::vector<int64_t> rejected_revolutions;  // sweeps
  std::vector<int64_t> undetermined_revolutions;  // sweeps of pose blocks their hits do not determine (left out)
  std::vector<int> flagged_receivers;
  int revolutions = 0, blocks = 0, parameters = 0, residual_blocks = 0;
  int iterations = 0;
  double solve_seconds = 0, covariance_seconds = 0, total_seconds = 0;
  double min_eigen_ratio = 0;  // of the normalised reduced information matrix
  int rank = 0, calibration_dof = 0;
  std::string ceres_report;    // Summary::BriefReport of the last pass
  double chi2_per_dof = 0;
  // Moving: the last refit's move over the one before (in the information's
  // metric), its size and the geometric extrapolation of what is still to go
  // (sigma); 0 unchecked.
  double refit_rate = 0, refit_to_go_sigma = 0, refit_last_sigma = 0;
  int refit_count = 0;  // motion refits run

  const LandmarkEstimate* Find(int id) const {
    for (const auto& l : landmarks)
      if (l.id == id) return &l;
    return nullptr;
  }
};

CalibrationResult Calibrate(const CalibrationInput& in, const CalibrationOptions& opt);

// The motion at block k fitted to the poses of blocks k-window .. k+window
// less than max_gap_s from it: quadratics through pose k in time, of the
// positions (v, a) and of the rotation vectors Log(C_i C_k^T) (w, alpha);
// lines when fewer than 4 neighbours, zero without any.
struct BlockMotion {
  Twist twist;
  Vec3 accel = Vec3::Zero(), ang_accel = Vec3::Zero();
};
// degree 3: cubics (the jerk term fitted and dropped), which leaves the
// twist at k free of the bias a quadratic takes from a turning path
// (needs 6 neighbours, else quadratic).
BlockMotion FitMotion(const std::vector<Pose>& poses, const std::vector<double>& t_s, int k, int window,
                      double max_gap_s = 1.0, int degree = 2);

// ---------------------------------------------------------------------------
// From a timing recording to CalibrationInput: angles from the timings, a
// starting pose for every revolution from the transmitter's chain (or the
// tracker, moving), and the pose blocks.
struct RecordingOptions {
  enum class Motion { kStations, kMoving };
  Motion motion = Motion::kStations;
  int transmitter_id = -1;             // -1: the only one in the configuration (error if several)
  // Stations: consecutive revolutions whose hit angles stay within this of
  // the station's first revolution (most receivers, both planes) form one
  // station (at rest: the noise; moving at 0.2 m/s: minutes of arc per revolution).
  double station_tolerance_rad = 30 * kArcsec;
  int min_station_revolutions = 10;    // shorter stations (transit) are left out
  // Moving: a revolution whose starting pose lies further than this from the
  // median position of its +-5 neighbours is left out (a wrong solution).
  double start_pose_outlier_m = 0.02;
  std::string plugin_dir;              // "" = the configuration's, then the default
};

struct RecordingSummary {
  int revolutions_read = 0, revolutions_used = 0;
  int no_start_pose = 0;        // fewer than 3 receivers, or no OK pose from the chain (moving; a whole station: stations)
  int start_pose_outliers = 0;  // moving: of no_start_pose, those further than start_pose_outlier_m from their neighbours' median
  int transit_revolutions = 0;  // stations shorter than min_station_revolutions
  int hits_skipped = 0;
  std::vector<std::string> warnings;  // file:line: what (first 50)
};

// Returns false with *error (naming file, line and field) when the recording
// cannot be used: another transmitter's ids, an unknown receiver, nothing left.
bool PrepareRecording(const std::vector<TimedRevolution>& revs, const Config& cfg, const PluginHost& host,
                      const RecordingOptions& opt, const std::string& source, CalibrationInput* out,
                      RecordingSummary* summary, std::string* error);

// The starting position of receiver `id` (hits in `in`, not in its
// landmarks): the least-squares intersection of its lines of sight from the
// pose blocks' starting poses. False with *why when the lines do not
// determine it (fewer than 2, nearly parallel, behind the transmitter).
bool LocateReceiver(const CalibrationInput& in, int id, Vec3* L, std::string* why);

// The input's survey after `hold`: those ids fixed, every other approximate
// (free, or with its configured sigma). Empty `hold`: the configuration's.
bool ApplyHold(const std::vector<int>& hold, CalibrationInput* in, std::string* error);

// ---------------------------------------------------------------------------
// Simulated calibration recordings (tests, bench/calibration; calibration_sim.cc).
struct SimRecordingOptions {
  enum class Path { kStations, kDrive, kTrajectory };
  Path path = Path::kStations;
  int stations = 20;                 // kStations: random poses in lps::Volume ...
  int revolutions_per_station = 30;  // ... each held for this many consecutive revolutions
  double max_tilt = 10 * kDeg;       // pitch and roll of the station poses
  int revolutions = 3600;            // kDrive: consecutive revolutions along DrivePath
  struct DriveShape {                // kDrive: the drive's rotation (DrivePath)
    double tilt = 6 * kDeg;          // pitch and roll amplitude: an AGV's; larger determines the planes better
    double pitch_period_s = 17;      // pitch and roll are sinusoids of these periods
    double roll_period_s = 23;
    double yaw_period_s = 20;        // one turn about the spin axis
  } drive;
  // kTrajectory: `revolutions` consecutive revolutions along this (t in s
  // from the first strobe), e.g. an lps::CircleWeave.
  std::function<Pose(double t)> trajectory;
  double sigma = 2 * kArcsec;
  double outlier_probability = 0;    // lps::SimOptions
  uint64_t seed = 1;
};
// The drive of kDrive: a Lissajous figure through the volume (x 0.6-3.6,
// y 0.9-5.3, z 0.55-1.75 m, up to 0.35 m/s), turning about its spin axis
// once every yaw_period_s (20 s), pitch and roll +-tilt (6 deg) with periods
// of 17 s and 23 s. DrivePath(t): the default shape.
Pose DrivePath(double t, const SimRecordingOptions::DriveShape& shape);
Pose DrivePath(double t);
// Timing rows as lps_sim writes them (first_line: the CSV line of the row);
// truth poses at the strobes.
std::vector<TimedRevolution> SimulateRecording(const TransmitterCalibration& truth_cal, const LandmarkMap& truth_map,
                                               const SimRecordingOptions& o, std::vector<Pose>* truth = nullptr);

struct Perturbation {
  double landmark_max = 0.020;    // m: each landmark not held moves by a uniform length up to this, random direction
  double normal = 0.05 * kDeg;    // rad: both normals tilted by this (plane 1 within its frame convention, a = 0)
  double d = 0.5e-3;              // m: plane 2's offset (d1 is the frame's definition)
  bool planes = true;
  uint64_t seed = 1;
};
// `truth` with every landmark but `held` moved and marked survey: approximate
// (held: fixed), and the first transmitter's planes perturbed.
Config PerturbedConfig(const Config& truth, const std::vector<int>& held, const Perturbation& p);

// ---------------------------------------------------------------------------
// Outputs (calibration_report.cc).
// The configuration text `yaml_text` with the estimated landmarks (survey:
// approximate, sigma_mm: [sx, sy, sz]) and planes (with sigma_normal_arcsec,
// sigma_d_mm) of transmitter `tx_id` replaced. Loads with lps::LoadConfig.
std::string UpdatedConfigYaml(const std::string& yaml_text, int tx_id, const CalibrationResult& r);
std::string MarkdownReport(const CalibrationInput& in, const CalibrationResult& r, const std::string& command);
std::string JsonReport(const CalibrationInput& in, const CalibrationResult& r, const std::string& command);

}  // namespace calib
}  // namespace lps
