// Calibration of a site's fixed transmitters (their poses, optionally their
// Lighthouse factory terms) from recordings of a body moved through the
// volume (lps_calibrate --input-format cflog, docs/bodies.md).
//
// A bundle adjustment (Ceres) over
//  - each transmitter's pose (station frame to N), the reference one held:
//    it fixes the frame (N is the reference transmitter's frame as
//    configured); or, with a reference pose, none held and one epoch's
//    pose held at it;
//  - optionally the terms phase, tilt, gibmag, gibphase of every sweep;
//  - one epoch per pair of revolutions of two transmitters less than
//    epoch_window_s apart: the body's pose and velocity at the epoch's
//    instant, each hit at its own instant with the rotation over the
//    interval taken from the body's gyro when it has one; consecutive
//    epochs are linked by a white-acceleration motion prior.
// The scale comes from the body's sensor geometry, which is held. Starting
// values: the configured poses, and the body tracker's poses with them.
// Residuals are the raw-angle residuals of lps/lighthouse.h over each
// transmitter's sigma, with a Huber loss; hits beyond outlier_sigma after the
// first solve are dropped and the problem solved again.
#pragma once

#include <lps/lh2_input.h>
#include <lps/site.h>

#include <string>
#include <vector>

namespace lps {

struct StationCalibrationOptions {
  // The frame. By default the reference transmitter is held: N stays its
  // frame as configured.
  int reference_transmitter = -1;       // held; -1: the first configured
  // Or a reference pose of the body: no transmitter is held, and N is the
  // frame in which the body stood at reference_pose from reference_time_s
  // for reference_duration_s of the first recording, e.g. set down at the
  // room's origin. Every epoch of that window is held at it, to
  // reference_sigma_m / reference_sigma_rad. A small body fixes the
  // frame's rotation poorly: one epoch of a 30 mm deck at 3 m, ~30 mrad;
  // 2 s of standing still (~200 epochs), ~3 mrad, 10 mm at the stations.
  bool use_reference_pose = false;
  double reference_time_s = 0;
  double reference_duration_s = 1.0;
  Pose reference_pose;
  double reference_sigma_m = 1e-5, reference_sigma_rad = 1e-5;
  bool estimate_factory_terms = false;  // also phase, tilt, gibmag, gibphase per sweep
  double epoch_window_s = 0.012;        // two transmitters' revolutions this close form an epoch
  double min_epoch_spacing_s = 0.0;     // epochs are at least this far apart (thins a long recording)
  int max_epochs = 12000;               // beyond this, the recordings' later epochs are left out
  // Consecutive epochs less than link_max_gap_s apart are linked by the
  // motion between them (white acceleration of this 1-sigma, m/s^2): the
  // epochs' velocities are otherwise free to absorb an error in the
  // transmitters' relative pose (the two revolutions of an epoch are a few
  // milliseconds apart).
  double link_accel_sigma = 10.0;
  double link_max_gap_s = 0.05;
  double max_speed_m_s = 4.0;           // epochs whose tracked speed is above this are left out
  double huber_sigma = 3.0;             // Huber loss scale, in sigmas
  double outlier_sigma = 6.0;           // after the first solve, hits beyond this are dropped
  int max_iterations = 100;
  int num_threads = 2;
  bool compute_covariance = true;       // the transmitters' pose sigmas (Ceres' sparse QR)
  bool update_sigma = true;             // set each transmitter's sigma_rad to its robust residual RMS
  bool IsValid(std::string* why) const;
};

struct StationCalibrationSummary {
  enum class Status { kOk, kInvalidInput, kInsufficientData, kNotConverged };
  Status status = Status::kInvalidInput;
  std::string message;
  int epochs = 0;
  int links = 0;  // motion links between consecutive epochs
  int64_t hits = 0, outliers = 0;
  int iterations = 0;
  double initial_rms_rad = 0, final_rms_rad = 0;  // of the inlier residuals
  double covariance_s = 0;                         // time the covariance took
  struct Transmitter {
    int id = 0;
    bool held = false;
    double moved_m = 0, rotated_rad = 0;  // from the configured pose
    double rms_rad = 0;                   // residual RMS of its inlier hits
    double position_sigma_m = 0, rotation_sigma_rad = 0;  // 1 sigma (largest axis); 0 when not computed
    int64_t hits = 0;
  };
  std::vector<Transmitter> transmitters;
};
const char* ToString(StationCalibrationSummary::Status s);

// Calibrates `site` (its transmitters' poses, sigmas and, when asked, terms
// are replaced by the estimates) from the recordings of `body`. On a status
// other than kOk the site is left as it was.
StationCalibrationSummary CalibrateStations(const std::vector<Lh2Input>& recordings, const Body& body,
                                            const StationCalibrationOptions& options, SiteConfig* site);

}  // namespace lps
