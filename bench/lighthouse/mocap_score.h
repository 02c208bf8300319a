// Scoring an estimated trajectory against motion capture.
//
// The recordings: a Crazyflie with a Lighthouse deck, flown or carried, and
// motion capture (Optitrack, 300 Hz) of the markers on it. LPS estimates the
// deck's pose on the drone's log clock (microseconds) in LPS's frame; motion
// capture gives the centroid of the markers (not the deck centre, and no
// orientation) on its own clock (milliseconds) and in its own frame. The two
// clocks differ by an offset and a rate (the log clock runs about 1 % slow).
//
// Alignment model, fitted jointly:
//   t_mocap_ms = offset_ms + scale * t_log_ms            (t_log_ms = t_us / 1000)
//   p_mocap    = R p_lps + t + R C_i lever               (lever: body frame, deck -> marker centroid)
// The clock map starts from the LED events (the drone logs when the markers'
// LEDs switch on and off; those are motion capture's first and last frames
// with markers seen), then a grid search over the offset (1 ms steps; the
// rigid alignment and the lever arm in closed form at each), then robust
// least-squares fits (Ceres, Huber loss, outliers and the poses interpolated
// from frames next to them left out) in which the offset is a continuous
// parameter: motion capture is interpolated linearly in time, so the
// residuals are continuous in it. Each fit keeps the pair of frames each
// pose is interpolated from; the next one re-selects them at the new clock,
// until the selection repeats.
//
// Motion capture is only interpolated between frames at most
// max_interp_gap_ms apart, never across a gap: poses whose mapped time falls
// in a gap (or outside the recording) are not scored.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

namespace lps::bench {

struct EstimatedPose {
  int64_t t_us = 0;                                      // drone log clock
  Eigen::Vector3d p = Eigen::Vector3d::Zero();           // deck position, LPS frame (m)
  Eigen::Matrix3d C = Eigen::Matrix3d::Identity();       // body -> LPS frame
  Eigen::Matrix3d cov_p = Eigen::Matrix3d::Zero();       // position covariance (m^2); zero = none reported
  bool ok = false;                                       // only OK poses are fitted and scored
};

struct MocapSample {
  double t_ms = 0;                                       // motion capture clock
  Eigen::Vector3d p = Eigen::Vector3d::Zero();           // marker centroid, motion capture frame (m); NaN = markers not seen
};

// The samples whose time and position are all finite (rows where the markers
// were not seen are NaN in Optitrack exports), in their original order.
std::vector<MocapSample> DropMissing(const std::vector<MocapSample>& mocap);

// Motion capture samples from a row-major rows x cols array (as ReadNpy2d
// returns it): the time in column t_col (times t_to_ms gives milliseconds),
// the position in columns x_col, x_col + 1, x_col + 2 (times p_to_m gives
// metres). Rows with a non-finite value in those columns are dropped.
// Returns false (with *error) if the columns are out of range.
bool MocapFromArray(const std::vector<double>& data, int rows, int cols, int t_col, int x_col, double t_to_ms,
                    double p_to_m, std::vector<MocapSample>* out, std::string* error);

struct ScoreOptions {
  double search_ms = 100;          // the clock-offset grid search spans +-search_ms around the LED alignment (1 ms steps)
  double max_lever_m = 0.05;       // each component of the body-frame lever arm is bounded by +-max_lever_m
  double max_interp_gap_ms = 20;   // mocap is interpolated linearly only between frames this close; never across gaps
  // Assumed mocap error per axis (1 sigma) of a frame, independent between
  // frames; for NEES the interpolated value's variance, sigma^2 (w^2 +
  // (1 - w)^2) with w the interpolation weight, is added to the covariance.
  double mocap_sigma_m = 0.0002;
  double static_speed_m_s = 0.01;  // jitter windows: mocap speed below this
  double static_min_s = 1.0;       // jitter windows last at least this long
  double speed_window_s = 0.1;     // mocap speed: least-squares slope of the frames within this span (smoothing)
  // A mocap frame farther than this from the straight line between its two
  // neighbours (both within max_interp_gap_ms) is dropped as a glitch, one
  // frame at a time (the largest first); 0 keeps every frame. 1 cm at 300 Hz
  // would need an acceleration near 2000 m/s^2.
  double mocap_glitch_m = 0.01;
  // The LED events give the clock rate; refuse when it is further than this
  // from 1 (the events do not belong to this motion capture recording).
  double max_clock_rate_error = 0.05;
  // Robust fit: poses with a residual above outlier_sigmas robust sigmas (per
  // axis) are left out of each fit (never out of the statistics), and the
  // fit uses a Huber loss at 3 robust sigmas of the residual norm.
  double outlier_sigmas = 6;
  int max_num_iterations = 100;    // per Ceres solve
  // Also fit a spatial scale k (p_mocap = k R p_lps + ...): a diagnostic of
  // the estimate's scale (e.g. a calibration's), not the scoring rule.
  bool fit_space_scale = false;
  // Robust fits at most: each selects the poses with mocap at the current
  // clock, their segments and the inliers; they end when the selection repeats.
  int refits = 8;

  bool IsValid(std::string* why) const;
};

struct ScoreResult {
  bool ok = false;
  std::string message;  // why not, when !ok; otherwise a summary (and notes, e.g. a lever at its bound)

  // Alignment: t_mocap_ms = offset_ms + scale * t_log_ms ; p_mocap = R p_lps + t + R C_i lever (fitted).
  double offset_ms = 0, scale = 1;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d lever = Eigen::Vector3d::Zero();
  double space_scale = 1;       // k, fitted only with ScoreOptions::fit_space_scale
  bool lever_at_bound = false;  // a lever component ended on +-max_lever_m

  int64_t n_scored = 0;         // OK poses with mocap within the interpolation rule
  int64_t n_fit = 0;            // of those, used in the last fit (the inliers)
  int64_t n_mocap_frames = 0;   // finite mocap frames used
  int64_t n_mocap_glitches = 0; // frames dropped by the glitch rule
  double mean_mm = 0, rms_mm = 0, p95_mm = 0, max_mm = 0;  // |error| over the scored poses
  double jitter_mm = -1;        // RMS of consecutive 3-D position differences over static windows, -1 if none
  double mocap_jitter_mm = -1;  // the same for motion capture's own frames in those windows
  int n_static_windows = 0;
  double static_s = 0;          // total duration of the static windows (s)
  // Position NEES (3 dof) with covariance R cov_p R^T + the interpolated mocap variance, over
  // the scored poses that report a covariance; -1 if none (or ScorePositions).
  double nees_mean = -1;
  double nees_outside_999 = -1; // fraction above chi2_3(0.999) = 16.266
  // Per scored pose, in time order (for plots):
  std::vector<double> t_s;        // mocap-clock time since the first scored pose (s)
  std::vector<double> err_mm;     // |error|
  std::vector<Eigen::Vector3d> err_m;  // mocap minus the aligned estimate, mocap frame (m)
  std::vector<double> sigma3_mm;  // 3 sqrt(largest eigenvalue of the NEES covariance); 0 without a covariance
  std::vector<int> pose_index;    // index into the estimates
};

// Aligns the estimates with motion capture (clock, frame and lever arm) and
// scores them. marker_on_us / marker_off_us: the log times of the LED events
// (mode 1 and mode 0); they map to the first and last finite mocap frames.
// Non-finite mocap samples are ignored; the samples need not be sorted.
// Never throws; on failure ok = false and message says why.
ScoreResult ScoreTrajectory(const std::vector<EstimatedPose>& est, const std::vector<MocapSample>& mocap,
                            int64_t marker_on_us, int64_t marker_off_us, const ScoreOptions& o);

// The same alignment for positions without orientation (the drone's own
// estimates): the lever arm is fixed at zero, C is ignored, no NEES
// (sigma3_mm still comes from cov_p where it is reported).
ScoreResult ScorePositions(const std::vector<EstimatedPose>& est, const std::vector<MocapSample>& mocap,
                           int64_t marker_on_us, int64_t marker_off_us, const ScoreOptions& o);

// Whether PlotError can draw (the library was built with Cairo).
bool PlotAvailable();

// Writes a PNG: |error| (mm) of each scored pose over time, with the
// 3 sigma bound (sigma3_mm) as a shaded band, the title and a summary line.
// Returns false with *error if there is nothing to plot, the file cannot be
// written, or the library was built without Cairo.
bool PlotError(const ScoreResult& r, const std::string& title, const std::string& png_path, std::string* error);

}  // namespace lps::bench
