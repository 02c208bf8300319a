// Tracking evaluation: runs an lps::Pipeline, built from a
// configuration through a PluginHost as the node builds it, over a motion
// scenario's revolutions in order, and scores what the pipeline reports
// against the truth.
//
// Per class, over the revolutions after the warm-up (1 s from the first strobe):
//  - position and rotation RMSE over the OK poses, each divided by the static
//    single-revolution Cramér–Rao bound at the true strobe pose,
//    sqrt(mean trace of the block of (J^T J)^-1 sigma^2), J the Jacobian of the
//    hit angles of the receivers seen in that revolution with respect to
//    (x, y, z, rx, ry, rz) at a frozen pose (lps::PoseCovariance); and the
//    per-revolution normalised ratios sqrt(mean(|e|^2 / trace of the block));
//  - NEES = e^T P^-1 e with P the reported covariance and
//    e = (T_est - T_true, Log(C_est C_true^T)) (the rotation about the fixed N
//    axes of lps/types.h: C_est = Exp([r]x) C_true); the mean over OK poses
//    (ideal 6) and the fraction above the 99.9 % chi^2 gate (6 dof: 22.458);
//  - the fraction of revolutions with status OK (HIGH_RESIDUAL and failures
//    are not OK), the OK poses off by more than 1 cm or 0.01 rad ("wrong");
//  - with noise_free_pass, the same scenario again with sigma = 0 and no
//    outliers (dropout kept): RMS position error of the OK poses (mm), the
//    model error;
//  - after each event (and after the start), the first-OK-pose revolution
//    index counted from the event's first revolution (0 = that revolution).
// A revolution with a receiver reported twice (hits across the strobe) is
// given to the pipeline as it is (lps::ValidateInput rejects it today).
#pragma once

#include <lps/config.h>
#include <lps/motion_scenarios.h>
#include <lps/plugin_host.h>
#include <lps/status.h>
#include <lps/types.h>

#include <string>
#include <vector>

namespace lps {

inline constexpr double kChi2Gate6Dof999 = 22.458;  // 99.9 % quantile of chi^2 with 6 dof

struct TrackEvalOptions {
  double warmup_s = 1.0;           // revolutions with a strobe earlier than this are not scored
  int revolutions = 0;             // > 0: replaces the scenario's duration (CI-sized runs)
  bool noise_free_pass = true;     // also run with sigma = 0 (model error)
  double chi2_gate = kChi2Gate6Dof999;
  double wrong_pos_m = 0.01;       // an OK pose further off than this is "wrong"
  double wrong_rot_rad = 0.01;
  int transmitter_index = 0;       // which transmitter of the configuration runs the scenario
  bool keep_records = false;       // fill TrackEvalResult::records (plots)
  // Angular-rate input: a body-frame gyro sampled at gyro_rate_hz (0: none)
  // from the scenario's exact trajectory, with white noise gyro_sigma and a
  // constant bias of gyro_bias (rad/s, along a fixed unit axis) per run.
  double gyro_rate_hz = 0;
  double gyro_sigma = 0.002;
  double gyro_bias = 0;
  bool IsValid(std::string* error) const;
};

// One revolution as the pipeline reported it.
struct TrackRecord {
  int64_t index = 0;      // revolution index in the run (gaps skip indices)
  double t_s = 0;         // strobe time since the first strobe
  SolveStatus status = SolveStatus::INTERNAL_ERROR;
  bool scored = false;    // after the warm-up
  Vec6 error = Vec6::Zero();        // (T_est - T_true, Log(C_est C_true^T)); zero without a pose
  Mat6 covariance = Mat6::Zero();   // reported
  bool has_covariance = false;
  double nees = 0;                  // NaN without a covariance
  Mat6 crb = Mat6::Zero();          // static single-revolution bound at the truth
  bool crb_ok = false;
  int receivers = 0;                // hits given to the pipeline
};

struct EventOutcome {
  ScenarioEventType type = ScenarioEventType::kGap;
  double t_s = 0;
  int first_ok = -1;              // revolutions from the event's first revolution to the first OK pose; -1 never
  bool first_ok_wrong = false;    // that pose is off by more than the "wrong" thresholds
  double first_ok_error_m = 0;
};

struct TrackEvalResult {
  std::string scenario, description, chain;
  int revolutions = 0;     // given to the pipeline
  int scored = 0;          // after the warm-up
  int ok = 0;              // scored with status OK
  int with_pose_not_ok = 0;  // scored, HIGH_RESIDUAL (flagged pose)
  double ok_fraction = 0;
  double pos_rmse_m = 0, pos_crb_m = 0, pos_ratio = 0;
  double rot_rmse_rad = 0, rot_crb_rad = 0, rot_ratio = 0;
  // The same per revolution: sqrt(mean(|e|^2 / trace of the bound block)).
  // Equal to the ratios above when the geometry is the same in every
  // revolution; with receivers missing, the ratios above are dominated by
  // the few revolutions of poor geometry (huge bound), these are not.
  double pos_ratio_per_rev = 0, rot_ratio_per_rev = 0;
  double mean_nees = 0;
  double gate_fraction = 0;   // of OK poses with a covariance, NEES above the gate
  int no_covariance = 0;      // OK poses without a covariance (not in the NEES statistics)
  int wrong = 0;              // OK poses off by > wrong_pos_m or > wrong_rot_rad
  double worst_pos_m = 0;
  double noise_free_pos_rms_mm = -1;  // -1 when not run or no OK pose
  double noise_free_rot_rms_rad = -1;
  int first_ok = -1;                  // from the first revolution of the run
  std::vector<EventOutcome> events;
  std::vector<TrackRecord> records;   // TrackEvalOptions::keep_records
};

// Runs the scenario. Returns false with *error on set-up failure (options,
// unknown transmitter, a pipeline that cannot be created).
bool EvaluateTracking(const PluginHost& host, const Config& cfg, const MotionScenario& sc,
                      const TrackEvalOptions& opt, TrackEvalResult* out, std::string* error);

// The NEES error vector of an estimate against the truth (exact: the
// rotation part is the rotation vector of C_est C_true^T).
Vec6 PoseError(const Pose& est, const Pose& truth);

}  // namespace lps
