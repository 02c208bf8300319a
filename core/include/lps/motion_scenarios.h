// Motion scenarios: the continuous robot motions (and the events) on which a
// tracker is evaluated. Each is a smooth lps::Trajectory (pose as
// a function of time, t = 0 at the first strobe) in the reference volume of
// config/lps.yaml's landmarks, the simulator options (noise, dropout,
// outliers, seed) and the events (gap, jump, cold start). Simulated with
// lps::Simulator::Run, so every hit is at the pose of its own instant.
//
// Names (MotionScenarioNames() lists them in this order):
//   static                    standing still
//   circle_0.2, circle_0.5, circle_1.0
//                             circle R 1.5 m about (2.2, 3.2, 1.2) at 0.2/0.5/1.0 m/s,
//                             heading along the tangent +- a 12 deg weave (period 6 s),
//                             pitch 1 deg, roll 0.5 deg (lps::CircleWeave)
//   figure_eight_0.5          figure eight (x 1.45-2.95, y 1.0-5.4 m) at a constant 0.5 m/s,
//                             heading along the tangent (yaw rate up to 0.91 rad/s in the lobes)
//   stop_and_go               3 m line along +y at 1 m/s, 1 m/s^2 ramps, 2 s stops,
//                             there and back (reversing, heading fixed)
//   turn_30, turn_90          turning in place at 30 and 90 deg/s (anticlockwise)
//   dirty_circle_0.5          circle_0.5 with 5 % of hit times 1 arc-minute off
//                             (outliers) and 10 % of receivers missing per revolution
//   blocked10_circle_0.5, blocked20_circle_0.5
//                             circle_0.5 with 10 % / 20 % of receivers blocked per revolution
//   gap_circle_0.5            circle_0.5 with a 2 s gap without data at t = 4 s
//   jump_circle_0.5           circle_0.5 with a 1 m jump (kidnapped robot) at t = 4 s
//                             (teleported 1 m along the circle, heading jumps by 39 deg)
//   cold_start_circle_0.5     circle_0.5; the estimator is restarted cold at t = 4 s
//
// The trajectory is continuous except at a jump event. Moving paths keep
// pitch 1 deg and roll 0.5 deg.
#pragma once

#include <lps/calibration.h>
#include <lps/simulator.h>
#include <lps/types.h>

#include <memory>
#include <string>
#include <vector>

namespace lps {

enum class ScenarioEventType {
  kGap,        // no data for duration_s from t_s (revolutions with strobes in [t_s, t_s + duration_s) are dropped)
  kJump,       // the trajectory jumps at t_s (a kidnapped robot); data continue
  kColdStart,  // the estimator is restarted cold at t_s (a fresh Pipeline, as after a node restart); data continue
};
const char* ToString(ScenarioEventType t);

struct ScenarioEvent {
  ScenarioEventType type = ScenarioEventType::kGap;
  double t_s = 0;         // since the first strobe; set on a strobe instant
  double duration_s = 0;  // kGap: length of the gap
  double jump_m = 0;      // kJump: distance jumped
};

struct MotionScenario {
  std::string name;
  std::string description;  // one line, for reports
  Trajectory trajectory;
  double duration_s = 10;   // simulated time from the first strobe
  SimOptions sim;           // sigma 2", seed, dropout, outliers
  std::vector<ScenarioEvent> events;
  bool moving = true;       // false: standing still (acceptance: RMSE <= 1.1 x CRLB; moving <= 1.5 x)
  bool dirty = false;       // outliers or missing/blocked receivers (acceptance: >= 95 % OK instead of 98 %)
  // Nominal speed (m/s) and yaw rate (rad/s) bounds of the path, for tests:
  // the speed never exceeds max_speed, the yaw rate never exceeds max_yaw_rate.
  double max_speed = 0;
  double max_yaw_rate = 0;

  // Number of revolutions in duration_s at the calibration's speed (before a gap removes any).
  int Revolutions(const TransmitterCalibration& cal) const;
};

// All scenario names, in the order of the table above.
const std::vector<std::string>& MotionScenarioNames();

// Builds a scenario by name. Returns false with *error (listing the names) for an unknown name.
bool MakeMotionScenario(const std::string& name, MotionScenario* out, std::string* error);

// Simulates a scenario: lps::Simulator::Run over its revolutions with its
// options (or `override_opt` when given), then drops the revolutions in gaps.
// `revolutions` > 0 replaces the scenario's duration.
std::vector<SimRevolution> SimulateScenario(const MotionScenario& sc, const TransmitterCalibration& cal,
                                            const LandmarkMap& map, const SimOptions* override_opt = nullptr,
                                            int revolutions = 0);

// The path shapes, for reuse (the scenarios are built from them).
// Figure eight at constant speed: p(phi) = center + (ax sin 2phi, ay sin phi, 0),
// phi advanced so that |dp/dt| = speed (arc length tabulated at construction);
// heading along the tangent, constant pitch and roll.
struct FigureEight {
  FigureEight(const Vec3& center, double ax, double ay, double speed, double pitch, double roll);
  Pose operator()(double t) const;
  Vec3 Position(double phi) const;
  double Phase(double t) const;  // phi at time t

  Vec3 center;
  double ax, ay, speed, pitch, roll;
  double dt_table = 1e-3;       // tabulation step, s
  std::shared_ptr<const std::vector<double>> table;  // phi at k * dt_table over one loop (shared by copies)
  double loop_s = 0;            // time of one loop
};

// Back and forth on a straight line with a trapezoidal speed profile
// (accelerate, cruise, decelerate), a stop at each end; heading fixed.
struct StopAndGo {
  Vec3 start{1.7, 1.7, 1.0};
  Vec3 dir{0, 1, 0};        // unit
  double length = 3.0;      // m
  double speed = 1.0;       // m/s
  double accel = 1.0;       // m/s^2
  double stop_s = 2.0;      // s
  double initial_stop_s = 1.0;  // standing at the start first
  double heading = kPi / 2, pitch = 1 * kDeg, roll = 0.5 * kDeg;
  double Distance(double t) const;  // along the line, in [0, length]
  Pose operator()(double t) const;
};

// Turning in place about the vertical at `rate` rad/s (anticlockwise > 0).
struct TurnInPlace {
  Vec3 position{2.2, 3.2, 1.2};
  double rate = 30 * kDeg;
  double heading0 = 0, pitch = 1 * kDeg, roll = 0.5 * kDeg;
  Pose operator()(double t) const;
};

// C = Rz(heading) Rx(pitch) Ry(roll), the attitude convention of lps::CircleWeave.
Mat3 HeadingPitchRoll(double heading, double pitch, double roll);

}  // namespace lps
