// Simulated calibration recordings for the tests and bench/calibration
// (lps/calibration_ba.h).
#include <lps/calibration_ba.h>
#include <lps/simulator.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace lps::calib {

Pose DrivePath(double t) { return DrivePath(t, SimRecordingOptions::DriveShape{}); }

Pose DrivePath(double t, const SimRecordingOptions::DriveShape& s) {
  const double w = kTwoPi;
  const Vec3 T(2.1 + 1.5 * std::sin(w * t / 60), 3.1 + 2.2 * std::sin(w * t / 40 + 0.5), 1.15 + 0.6 * std::sin(w * t / 30));
  EulerAngles e;
  e.yaw = std::fmod(w * t / s.yaw_period_s, kTwoPi);
  e.pitch = s.tilt * std::sin(w * t / s.pitch_period_s);
  e.roll = s.tilt * std::sin(w * t / s.roll_period_s + 1.0);
  Pose p;
  p.C = FromEuler(e);
  p.T = T;
  return p;
}

std::vector<TimedRevolution> SimulateRecording(const TransmitterCalibration& truth_cal, const LandmarkMap& truth_map,
                                               const SimRecordingOptions& o, std::vector<Pose>* truth) {
  SimOptions so;
  so.sigma = o.sigma;
  so.seed = o.seed;
  so.outlier_probability = o.outlier_probability;
  Simulator sim(truth_cal, truth_map, so);
  std::vector<SimRevolution> revs;
  const int64_t period = static_cast<int64_t>(std::llround(PeriodNs(truth_cal.omega)));
  if (o.path == SimRecordingOptions::Path::kStations) {
    std::mt19937_64 rng(o.seed * 7919 + 17);
    int64_t sweep = 0, t0 = so.start_ns;
    for (int s = 0; s < o.stations; ++s) {
      const Pose p = RandomPose(rng, Volume{}, o.max_tilt);
      for (int k = 0; k < o.revolutions_per_station; ++k) {
        revs.push_back(sim.Revolution(sweep++, t0, [&](double) { return p; }));
        t0 += period;
      }
      t0 += 150 * period;  // 5 s to drive to the next station (not recorded)
      sweep += 150;
    }
  } else if (o.path == SimRecordingOptions::Path::kTrajectory && o.trajectory) {
    revs = sim.Run(o.trajectory, o.revolutions);
  } else {
    revs = sim.Run([&](double t) { return DrivePath(t, o.drive); }, o.revolutions);
  }
  std::vector<TimedRevolution> out;
  int line = 2;  // after the header
  for (const auto& r : revs) {
    TimedRevolution t;
    t.transmitter_id = r.transmitter_id;
    t.sweep = r.sweep;
    t.hits = r.hits;
    t.first_line = line;
    line += static_cast<int>(r.hits.size());
    if (truth) truth->push_back(r.truth);
    if (!t.hits.empty()) out.push_back(std::move(t));
  }
  return out;
}

Config PerturbedConfig(const Config& truth, const std::vector<int>& held, const Perturbation& p) {
  Config c = truth;
  std::mt19937_64 rng(p.seed * 104729 + 3);
  std::normal_distribution<double> g(0, 1);
  std::uniform_real_distribution<double> u(0, 1);
  LandmarkMap m;
  for (Landmark l : truth.landmarks.all()) {
    LandmarkSurvey& s = c.landmark_survey[l.id];
    s = LandmarkSurvey();
    const bool hold = std::find(held.begin(), held.end(), l.id) != held.end();
    if (!hold) {
      const Vec3 dir = Vec3(g(rng), g(rng), g(rng)).normalized();
      l.p += dir * p.landmark_max * u(rng);
      s.kind = LandmarkSurvey::Kind::kApproximate;
    }
    m.Add(l);
  }
  c.landmarks = m;
  if (p.planes && !c.transmitters.empty()) {
    TransmitterCalibration& cal = c.transmitters[0].calib;
    // Plane 1: turned about the body axis in its plane at the strobe
    // (h1 = e_z x n1), so that it stays within the frame convention (n1 . X_b = 0).
    Plane& p1 = cal.planes[0];
    const double s1 = u(rng) < 0.5 ? -1 : 1;
    const Vec3 ax1 = Vec3::UnitZ().cross(p1.n).normalized();  // h1: n1 turns in the plane of n1 and e_z
    p1.n = (Eigen::AngleAxisd(s1 * p.normal, ax1) * p1.n).normalized();
    Plane& p2 = cal.planes[1];
    Vec3 r = Vec3(g(rng), g(rng), g(rng));
    r = (r - r.dot(p2.n) * p2.n).normalized();
    p2.n = (Eigen::AngleAxisd(p.normal, r) * p2.n).normalized();
    p2.d += (u(rng) < 0.5 ? -1 : 1) * p.d;
  }
  return c;
}

}  // namespace lps::calib
