#include <lps/motion_scenarios.h>

#include <cmath>
#include <cstdio>
#include <string>

namespace lps {

const char* ToString(ScenarioEventType t) {
  switch (t) {
    case ScenarioEventType::kGap: return "gap";
    case ScenarioEventType::kJump: return "jump";
    case ScenarioEventType::kColdStart: return "cold_start";
  }
  return "?";
}

Mat3 HeadingPitchRoll(double heading, double pitch, double roll) {
  return (Eigen::AngleAxisd(heading, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitX()) *
          Eigen::AngleAxisd(roll, Vec3::UnitY()))
      .toRotationMatrix();
}

int MotionScenario::Revolutions(const TransmitterCalibration& cal) const {
  return std::max(1, static_cast<int>(std::floor(duration_s / cal.PeriodSeconds() + 1e-6)));
}

// ---- Figure eight ----

namespace {

// d phi / dt = speed / |p'(phi)|, p'(phi) = (2 ax cos 2phi, ay cos phi).
double PhaseRate(double phi, double ax, double ay, double speed) {
  return speed / std::hypot(2 * ax * std::cos(2 * phi), ay * std::cos(phi));
}

double Rk4(double phi, double h, double ax, double ay, double speed) {
  const double k1 = PhaseRate(phi, ax, ay, speed);
  const double k2 = PhaseRate(phi + 0.5 * h * k1, ax, ay, speed);
  const double k3 = PhaseRate(phi + 0.5 * h * k2, ax, ay, speed);
  const double k4 = PhaseRate(phi + h * k3, ax, ay, speed);
  return phi + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
}

}  // namespace

FigureEight::FigureEight(const Vec3& c, double ax_, double ay_, double speed_, double pitch_, double roll_)
    : center(c), ax(ax_), ay(ay_), speed(speed_), pitch(pitch_), roll(roll_) {
  auto tab = std::make_shared<std::vector<double>>();
  tab->push_back(0.0);
  while (tab->back() < kTwoPi) tab->push_back(Rk4(tab->back(), dt_table, ax, ay, speed));
  // The loop time: the instant within the last step where phi = 2 pi (Newton on the RK4 step).
  const size_t k = tab->size() - 2;
  double h = (kTwoPi - (*tab)[k]) / PhaseRate((*tab)[k], ax, ay, speed);
  for (int it = 0; it < 20; ++it) {
    const double f = Rk4((*tab)[k], h, ax, ay, speed) - kTwoPi;
    const double df = PhaseRate(Rk4((*tab)[k], h, ax, ay, speed), ax, ay, speed);
    h -= f / df;
    if (std::fabs(f) < 1e-15) break;
  }
  loop_s = static_cast<double>(k) * dt_table + h;
  table = tab;
}

double FigureEight::Phase(double t) const {
  const double n = std::floor(t / loop_s);
  const double tau = t - n * loop_s;
  size_t k = static_cast<size_t>(std::floor(tau / dt_table));
  if (k >= table->size()) k = table->size() - 1;
  return kTwoPi * n + Rk4((*table)[k], tau - static_cast<double>(k) * dt_table, ax, ay, speed);
}

Vec3 FigureEight::Position(double phi) const {
  return center + Vec3(ax * std::sin(2 * phi), ay * std::sin(phi), 0.0);
}

Pose FigureEight::operator()(double t) const {
  const double phi = Phase(t);
  Pose p;
  p.T = Position(phi);
  const double heading = std::atan2(ay * std::cos(phi), 2 * ax * std::cos(2 * phi));
  p.C = HeadingPitchRoll(heading, pitch, roll);
  return p;
}

// ---- Stop and go ----

double StopAndGo::Distance(double t) const {
  const double vp = std::min(speed, std::sqrt(accel * length));  // peak speed (triangular if the line is short)
  const double ta = vp / accel;
  const double da = 0.5 * accel * ta * ta;
  const double tc = (length - 2 * da) / vp;
  const double tgo = 2 * ta + tc;
  auto go = [&](double tau) {  // distance after tau seconds of one leg
    if (tau <= 0) return 0.0;
    if (tau < ta) return 0.5 * accel * tau * tau;
    if (tau < ta + tc) return da + vp * (tau - ta);
    if (tau < tgo) return length - 0.5 * accel * (tgo - tau) * (tgo - tau);
    return length;
  };
  if (t < initial_stop_s) return 0.0;
  const double cycle = 2 * (tgo + stop_s);
  double tau = std::fmod(t - initial_stop_s, cycle);
  if (tau < tgo) return go(tau);
  tau -= tgo;
  if (tau < stop_s) return length;
  tau -= stop_s;
  if (tau < tgo) return length - go(tau);
  return 0.0;
}

Pose StopAndGo::operator()(double t) const {
  Pose p;
  p.T = start + dir * Distance(t);
  p.C = HeadingPitchRoll(heading, pitch, roll);
  return p;
}

// ---- Turning in place ----

Pose TurnInPlace::operator()(double t) const {
  Pose p;
  p.T = position;
  p.C = HeadingPitchRoll(heading0 + rate * t, pitch, roll);
  return p;
}

// ---- The scenarios ----

const std::vector<std::string>& MotionScenarioNames() {
  static const std::vector<std::string> names = {
      "static",          "circle_0.2",           "circle_0.5",           "circle_1.0",
      "figure_eight_0.5", "stop_and_go",         "turn_30",              "turn_90",
      "dirty_circle_0.5", "blocked10_circle_0.5", "blocked20_circle_0.5", "gap_circle_0.5",
      "jump_circle_0.5", "cold_start_circle_0.5"};
  return names;
}

namespace {

CircleWeave Circle(double speed) {
  CircleWeave c;  // R 1.5 m about (2.2, 3.2, 1.2), weave 12 deg / 6 s, pitch 1, roll 0.5 deg
  c.speed = speed;
  return c;
}

// Yaw rate bound of CircleWeave: speed / R + weave * 2 pi / period.
double CircleYawRate(const CircleWeave& c) { return c.speed / c.radius + c.weave * kTwoPi / c.weave_period; }

}  // namespace

bool MakeMotionScenario(const std::string& name, MotionScenario* out, std::string* error) {
  const auto& names = MotionScenarioNames();
  size_t index = 0;
  while (index < names.size() && names[index] != name) ++index;
  if (index == names.size()) {
    if (error) {
      *error = "unknown motion scenario '" + name + "'; available:";
      for (const auto& n : names) *error += " " + n;
    }
    return false;
  }
  MotionScenario sc;
  sc.name = name;
  sc.sim.sigma = 2 * kArcsec;
  sc.sim.hits_across_strobe = true;
  sc.sim.seed = 1300 + 17 * index;  // fixed, different per scenario
  sc.duration_s = 20;
  auto circle = [&](double speed) {
    const CircleWeave c = Circle(speed);
    sc.trajectory = c;
    sc.max_speed = speed;
    sc.max_yaw_rate = CircleYawRate(c);
  };
  if (name == "static") {
    Pose p;
    p.T = Vec3(2.2, 3.2, 1.2);
    p.C = HeadingPitchRoll(30 * kDeg, 1 * kDeg, 0.5 * kDeg);
    sc.trajectory = [p](double) { return p; };
    sc.moving = false;
    sc.duration_s = 10;
    sc.description = "standing still at (2.2, 3.2, 1.2) m, heading 30 deg";
  } else if (name == "circle_0.2" || name == "circle_0.5" || name == "circle_1.0") {
    const double v = std::stod(name.substr(7));
    circle(v);
    char b[160];
    std::snprintf(b, sizeof b, "circle R 1.5 m at %.1f m/s, heading along the tangent +-12 deg weave", v);
    sc.description = b;
  } else if (name == "figure_eight_0.5") {
    const FigureEight f(Vec3(2.2, 3.2, 1.2), 0.75, 2.2, 0.5, 1 * kDeg, 0.5 * kDeg);
    sc.trajectory = f;
    sc.max_speed = 0.5;
    // The curvature of (0.75 sin 2phi, 2.2 sin phi) peaks at 1.82 /m (numerically): yaw rate <= 0.912 rad/s.
    sc.max_yaw_rate = 0.92;
    sc.description = "figure eight 1.5 x 4.4 m at 0.5 m/s, heading along the tangent";
  } else if (name == "stop_and_go") {
    const StopAndGo s;
    sc.trajectory = s;
    sc.max_speed = s.speed;
    sc.max_yaw_rate = 0;
    sc.duration_s = 25;
    sc.description = "stop-and-go on a 3 m line, 1 m/s, 1 m/s^2 ramps, 2 s stops (reversing back)";
  } else if (name == "turn_30" || name == "turn_90") {
    TurnInPlace t;
    t.rate = std::stod(name.substr(5)) * kDeg;
    sc.trajectory = t;
    sc.max_speed = 0;
    sc.max_yaw_rate = t.rate;
    sc.duration_s = 12;
    sc.description = "turning in place at " + name.substr(5) + " deg/s";
  } else if (name == "dirty_circle_0.5") {
    circle(0.5);
    sc.sim.outlier_probability = 0.05;
    sc.sim.outlier_magnitude = 60 * kArcsec;
    sc.sim.dropout = 0.10;
    sc.dirty = true;
    sc.description = "circle 0.5 m/s, 5 % of hit times 1' off, 10 % of receivers missing";
  } else if (name == "blocked10_circle_0.5" || name == "blocked20_circle_0.5") {
    circle(0.5);
    sc.sim.dropout = name[7] == '1' ? 0.10 : 0.20;
    sc.dirty = true;
    sc.description = std::string("circle 0.5 m/s, ") + (name[7] == '1' ? "10" : "20") + " % of receivers blocked";
  } else if (name == "gap_circle_0.5") {
    circle(0.5);
    sc.duration_s = 12;
    sc.events.push_back({ScenarioEventType::kGap, 4.0, 2.0, 0.0});
    sc.description = "circle 0.5 m/s, 2 s without data at t = 4 s";
  } else if (name == "jump_circle_0.5") {
    const CircleWeave c = Circle(0.5);
    const double jump = 1.0, tj = 4.0;
    // Teleported along the circle by a chord of 1 m: phase + 2 asin(jump / 2R).
    const double dt = 2 * std::asin(jump / (2 * c.radius)) * c.radius / c.speed;
    sc.trajectory = [c, tj, dt](double t) { return t >= tj - 1e-7 ? c(t + dt) : c(t); };
    sc.max_speed = c.speed;
    sc.max_yaw_rate = CircleYawRate(c);
    sc.duration_s = 10;
    sc.events.push_back({ScenarioEventType::kJump, tj, 0.0, jump});
    sc.description = "circle 0.5 m/s, 1 m jump (kidnapped robot) at t = 4 s";
  } else if (name == "cold_start_circle_0.5") {
    circle(0.5);
    sc.duration_s = 10;
    sc.events.push_back({ScenarioEventType::kColdStart, 4.0, 0.0, 0.0});
    sc.description = "circle 0.5 m/s, estimator restarted cold at t = 4 s";
  }
  *out = std::move(sc);
  return true;
}

std::vector<SimRevolution> SimulateScenario(const MotionScenario& sc, const TransmitterCalibration& cal,
                                            const LandmarkMap& map, const SimOptions* override_opt, int revolutions) {
  const SimOptions& so = override_opt ? *override_opt : sc.sim;
  Simulator sim(cal, map, so);
  auto revs = sim.Run(sc.trajectory, revolutions > 0 ? revolutions : sc.Revolutions(cal));
  bool gaps = false;
  for (const auto& e : sc.events) gaps |= e.type == ScenarioEventType::kGap;
  if (!gaps) return revs;
  std::vector<SimRevolution> kept;
  kept.reserve(revs.size());
  for (auto& r : revs) {
    const double t = static_cast<double>(r.t0 - so.start_ns) * 1e-9;
    bool in_gap = false;
    for (const auto& e : sc.events)
      if (e.type == ScenarioEventType::kGap && t >= e.t_s - 1e-6 && t < e.t_s + e.duration_s - 1e-6) in_gap = true;
    if (!in_gap) kept.push_back(std::move(r));
  }
  return kept;
}

}  // namespace lps
