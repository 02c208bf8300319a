// The typed solver interface every plugin implements.
//
// A solver turns one revolution's observations of one transmitter into a
// pose, a status, a residual and a covariance (docs/solvers.md). It never emits a
// wrong pose silently: when it cannot do its job it returns a non-OK status
// with a message.
//
// Hot-path rules: Solve() does not throw and, after warm-up, should not
// allocate (messages are only written on failure).
#pragma once

#include <lps/calibration.h>
#include <lps/solver_options.h>
#include <lps/status.h>
#include <lps/types.h>

#include <memory>
#include <string>

namespace lps {

// One receiver's hit angles in one revolution.
struct Observation {
  int receiver_id = 0;
  Vec3 landmark = Vec3::Zero();  // surveyed position in N
  double theta[2] = {0, 0};      // hit angles of planes 1 and 2, rad, in [0, 2pi)
  // Time of each hit after the strobe is theta[m] / omega.
};

// One angular-rate (gyro) sample: body-frame rate in rad/s, at t seconds
// after this revolution's strobe (hub clock). Used by the tracker only.
struct RateSample {
  double t = 0;
  Vec3 w = Vec3::Zero();
};

struct SolveInput {
  const TransmitterCalibration* calib = nullptr;
  const LandmarkMap* landmarks = nullptr;
  const Observation* obs = nullptr;
  int num_obs = 0;
  double omega = 0;              // speed used to turn timings into angles (nominal or measured)
  const Pose* prior = nullptr;   // optional: previous stage's pose, or the tracked pose (wMPS eq. 30)
  const Twist* twist = nullptr;  // optional: motion over the revolution from tracking history
  const RateSample* rates = nullptr;  // optional: gyro samples of this revolution (tracker only)
  int num_rates = 0;
};

struct SolveResult {
  SolveStatus status = SolveStatus::INTERNAL_ERROR;
  std::string message;               // why, when status != OK
  Pose pose;                         // at the strobe instant; meaningful only when HasPose(status)
  Mat6 covariance = Mat6::Zero();    // docs/model.md convention, a priori from sigma
  bool has_covariance = false;
  double rms_residual_rad = 0;       // RMS of the wrapped hit-angle residuals over the receivers used
  int receivers_used = 0;
  int iterations = 0;
  int64_t solve_ns = 0;              // filled by the host (pipeline), not the solver
  bool has_twist = false;            // set by motion-aware solvers that estimated the twist
  Twist twist;
  // Covariance of the twist, row-major over (v, w) (the tracker's posterior
  // block; ROS's TwistWithCovariance order). Zero = unknown (a solver that
  // estimates a twist without one).
  Mat6 twist_covariance = Mat6::Zero();
  int candidates = 0;                // closed-form solvers: number of real solutions considered
  // Tracker (lps::Tracker): hits left out by the gate (or invalid), the
  // revolution's normalised innovation squared and its degrees of freedom
  // (accepted hits), and whether the manoeuvre retry (inflated process noise) was used.
  int hits_rejected = 0;
  double nis = 0;
  int nis_dof = 0;
  bool manoeuvre = false;

  void Fail(SolveStatus s, const char* msg) {
    status = s;
    message = msg;
  }
};

class Solver {
 public:
  virtual ~Solver() = default;
  virtual const char* name() const = 0;
  // Fills *out (status, pose, ...). Returns out->status.
  virtual SolveStatus Solve(const SolveInput& in, SolveResult* out) = 0;
};

// The one rule for large revolutions: a revolution of more than this many
// receivers is INVALID_INPUT for every solver (the fixed-capacity solvers
// hold kMaxReceivers observations; none silently uses a subset). The node's
// wire bound is larger, so such a sample reaches the validator and is
// answered TOO_MANY_HITS there (node.max_hits <= kMaxReceivers).
inline constexpr int kMaxReceivers = 64;

// Checks the inputs every solver needs (calibration present, at most
// kMaxReceivers observations, a finite positive rotor speed, finite angles in
// [0, 2pi), unique receiver ids). Returns false and fills out with INVALID_INPUT.
bool ValidateInput(const SolveInput& in, SolveResult* out);

// Common finish for solvers: residual RMS of the wrapped hit-angle residuals
// over all observations at out->pose, receivers_used, and the a priori
// covariance from calib->sigma. `motion`: the twist the solver modelled
// (each hit at the pose of its own instant); nullptr for frozen-pose solvers,
// whose residual is then computed with the frozen model they fitted.
void FinalizeResult(const SolveInput& in, SolveResult* out, const Twist* motion = nullptr);
// The same when the solver already has the residual RMS of out->pose under
// the same model (e.g. closed_form_3pt's candidate score): sets it,
// receivers_used and the covariance.
void FinalizeResultWithResidual(const SolveInput& in, SolveResult* out, double rms_residual_rad);

// Predicted wrapped residuals (measured - predicted) of one observation at a
// pose. Returns false if the landmark is out of reach at that pose.
bool HitResiduals(const TransmitterCalibration& cal, const Pose& pose, const Observation& o, double r[2]);

}  // namespace lps
