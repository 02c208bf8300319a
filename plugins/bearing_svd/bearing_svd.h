// bearing_svd: planar (x, y, heading) of a ground vehicle whose spin axis is
// vertical, from the receivers' azimuths in the body frame.
//
// Shimshoni, "On Mobile Robot Localization From Landmark Bearings", IEEE
// Trans. Robot. Autom. 2002 (the bearings paper): the homogeneous linear
// system in W = (cos theta, sin theta, T_x, T_y) with the variants `initial`,
// `bounded`, `scaled`, `weighted` (default), solved as the smallest
// eigenvector of the 4x4 normal matrix. The algebra is bearing_svd_core.h;
// this class feeds it from the LPS sensor model (docs/model.md, docs/solvers.md).
//
// Azimuths. Each receiver's body-frame line comes from its two hit angles
// (lps::BodyLineFromAngles, wMPS eq. 26, exact with the plane offsets d_m).
//  - Height known (option height_m, else the calibration's height, config key
//    transmitters[].height_m): with pitch = roll = 0 the receiver's body z is
//    L_z - height, so the line is intersected with that plane and the azimuth
//    of the intersection is exact (the offset d_2 costs nothing). Where the
//    line is (nearly) horizontal (|dir_z| < 1e-9, or the intersection lies
//    behind the transmitter) that receiver falls back to the direction's
//    azimuth (counted in `approx`, see below).
//  - Height unknown: the azimuth of the line's direction, an approximation
//    of order |d_2| / range (about 5e-4 rad at 5 m for the reference
//    hardware). After the solve, the height is estimated from the elevation of
//    each receiver's line at its horizontal range (mean over receivers), and
//    the solve repeated with exact azimuths at that height until the height
//    changes by < 1e-10 m, at most `height_iterations` times (default 5;
//    noise-free it typically stops after 3-4, see the tests).
//
// Weights. sigma_i of each azimuth is propagated from the hit-angle sigma
// (calibration): beta = atan2(y_b, x_b) with (x_b, y_b) from (theta_1,
// theta_2) at fixed z_b, d(x_b, y_b) = G^-1 dtheta with G the (x, y) columns
// of the hit-angle gradients.
//
// Output. C = Rz(theta) (yaw only; lps::ToEuler(C).yaw = -theta, pitch = roll
// = 0), T = (x, y, height). Pitch = roll = 0 and the height are assumptions,
// not estimates: the 6x6 covariance holds the planar 3x3 (x, y, rz) from the
// bearing Jacobian, (J^T diag(sigma_i^-2) J)^-1, placed at indices (0, 1, 5);
// z, rx, ry have zero variance (fixed by assumption) - except z when the
// height was estimated, where it gets the variance of the mean of the
// per-receiver height estimates. rms_residual_rad is the RMS of the azimuth
// misfits beta_i - beta_hat_i, each scaled to hit-angle units by
// sigma / sigma_i, so the pipeline's residual flag (factor x sigma) means
// "the azimuths do not fit a planar pose" (tilt, wrong height, a bad
// receiver); it is not the hit-angle residual, which also carries the
// elevation information the planar solve does not use (chain ml_refine
// after bearing_svd for that).
// iterations = total eigen-solves. The prior and twist are not used (the
// solve is closed-form and unique; motion within a revolution is ignored).
//
// Statuses: INVALID_INPUT (NaN / out-of-range angles, bad landmark),
// INSUFFICIENT_RECEIVERS (< 3 bearings), DEGENERATE_GEOMETRY (the robot on the
// circle through the landmarks: sv2/sv_max of the scaled system below
// degenerate_ratio, or the predicted position standard deviation above
// max_position_std_m; also receivers whose two planes do not meet in a lit
// line; also a weighted iteration that did not settle where the Jacobian is
// nearly singular), NOT_CONVERGED (weighted iteration did not settle in
// max_svds elsewhere).
#pragma once

#include <lps/solver.h>

#include "bearing_svd_core.h"

#include <memory>
#include <string>

namespace lps {

class BearingSvd final : public Solver {
 public:
  struct Options {
    bearing::Variant variant = bearing::Variant::kWeighted;
    double height_m = TransmitterCalibration::kNaN();  // NaN: the calibration's height (or estimate)
    int height_iterations = 5;       // height unknown: max re-solves with the estimated height (0: direction azimuths)
    double weight_tol = 1e-3;        // weighted: relative weight change counted as converged
    int max_svds = 10;               // weighted: eigen-solves before NOT_CONVERGED
    double degenerate_ratio = 1e-6;  // sv2/sv_max of the scaled system below this => DEGENERATE_GEOMETRY
    double max_position_std_m = 1.0; // predicted sqrt(var x + var y) above this => DEGENERATE_GEOMETRY (0: off)

    bool IsValid(std::string* error) const;
  };

  explicit BearingSvd(const Options& o) : opt_(o) {}
  static std::unique_ptr<BearingSvd> Create(const SolverOptions& so, std::string* error);
  const char* name() const override { return "bearing_svd"; }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) override;

  // Diagnostics of the last Solve (for tests and benches).
  struct Last {
    bool height_known = false;
    double height = 0;
    int approx = 0;  // receivers whose azimuth came from the line direction
    bearing::CoreResult core;
  };
  const Last& last() const { return last_; }

 private:
  Options opt_;
  Last last_;
};

}  // namespace lps
