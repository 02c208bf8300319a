#include <lps/model.h>
#include <lps/simulator.h>

#include <cmath>

namespace lps {

Simulator::Simulator(const TransmitterCalibration& cal, const LandmarkMap& map, const SimOptions& opt)
    : cal_(cal), map_(map), opt_(opt), rng_(opt.seed) {}

SimRevolution Simulator::Revolution(int64_t sweep, int64_t t0, const std::function<Pose(double)>& pose_at) {
  SimRevolution rev;
  rev.transmitter_id = cal_.id;
  rev.sweep = sweep;
  rev.t0 = t0;
  rev.truth = pose_at(0.0);
  const double period_ns = PeriodNs(cal_.omega);
  std::normal_distribution<double> noise(0.0, 1.0);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  for (const Landmark& lm : map_.all()) {
    // Draw every random number for every landmark so that occlusion and
    // visibility of one receiver never shift another's noise.
    const double n1 = noise(rng_), n2 = noise(rng_);
    const bool occluded = uni(rng_) < opt_.dropout;
    auto a = HitAngles(cal_, rev.truth.ToBody(lm.p));
    if (!a || occluded) continue;
    double th[2] = {(*a)[0], (*a)[1]};
    if (!opt_.freeze_pose) {
      // Each hit at the pose of its own instant: fixed point theta = hit(pose(theta / omega)).
      for (int m = 0; m < 2; ++m) {
        for (int it = 0; it < 6; ++it) {
          const Pose pm = pose_at(th[m] / cal_.omega);
          auto h = HitAngle(cal_.planes[m], pm.ToBody(lm.p));
          if (!h) break;
          double next = *h;
          // Stay on the same branch near the wrap: prefer the value closest to the current one.
          if (next - th[m] > kPi) next -= kTwoPi;
          if (th[m] - next > kPi) next += kTwoPi;
          const double change = std::fabs(next - th[m]);
          th[m] = next;
          if (change < 1e-15) break;
        }
      }
    }
    TimingHit hit;
    hit.receiver_id = lm.id;
    hit.t0 = t0;
    int64_t* tm[2] = {&hit.t1, &hit.t2};
    const double nz[2] = {n1, n2};
    for (int m = 0; m < 2; ++m) {
      const double theta = WrapTwoPi(th[m] + opt_.sigma * nz[m]);
      int64_t dt = static_cast<int64_t>(std::llround(theta / cal_.omega * 1e9));
      if (static_cast<double>(dt) >= period_ns) dt = static_cast<int64_t>(std::floor(period_ns));
      if (static_cast<double>(dt) >= period_ns) dt -= 1;
      *tm[m] = t0 + dt;
    }
    rev.hits.push_back(hit);
  }
  return rev;
}

std::vector<SimRevolution> Simulator::Run(const Trajectory& traj, int n) {
  std::vector<SimRevolution> out;
  out.reserve(n);
  const double spacing = opt_.revolution_spacing_s > 0 ? opt_.revolution_spacing_s : cal_.PeriodSeconds();
  for (int k = 0; k < n; ++k) {
    const double tk = k * spacing;
    const int64_t t0 = opt_.start_ns + static_cast<int64_t>(std::llround(tk * 1e9));
    if (opt_.freeze_pose) {
      const Pose p = traj(tk);
      out.push_back(Revolution(k, t0, [&](double) { return p; }));
    } else {
      out.push_back(Revolution(k, t0, [&](double dt) { return traj(tk + dt); }));
    }
  }
  return out;
}

std::vector<SimRevolution> Simulator::RunPoses(const std::vector<Pose>& poses) {
  std::vector<SimRevolution> out;
  out.reserve(poses.size());
  const double spacing = opt_.revolution_spacing_s > 0 ? opt_.revolution_spacing_s : cal_.PeriodSeconds();
  for (size_t k = 0; k < poses.size(); ++k) {
    const int64_t t0 = opt_.start_ns + static_cast<int64_t>(std::llround(k * spacing * 1e9));
    const Pose p = poses[k];
    out.push_back(Revolution(static_cast<int64_t>(k), t0, [&](double) { return p; }));
  }
  return out;
}

std::vector<ExactHit> ExactHits(const TransmitterCalibration& cal, const LandmarkMap& map, const Pose& pose) {
  std::vector<ExactHit> v;
  for (const Landmark& lm : map.all()) {
    auto a = HitAngles(cal, pose.ToBody(lm.p));
    if (!a) continue;
    v.push_back({lm.id, lm.p, {(*a)[0], (*a)[1]}});
  }
  return v;
}

Pose RandomPose(std::mt19937_64& rng, const Volume& vol, double max_tilt) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Pose p;
  for (int i = 0; i < 3; ++i) p.T[i] = vol.lo[i] + (vol.hi[i] - vol.lo[i]) * u(rng);
  EulerAngles e;
  e.yaw = -kPi + kTwoPi * u(rng);
  e.pitch = max_tilt * (2 * u(rng) - 1);
  e.roll = max_tilt * (2 * u(rng) - 1);
  p.C = FromEuler(e);
  return p;
}

Pose CircleWeave::operator()(double t) const {
  const double phi = phase + speed * t / radius;
  Pose p;
  p.T = center + radius * Vec3(std::cos(phi), std::sin(phi), 0.0);
  const double heading = phi + kPi / 2 + weave * std::sin(kTwoPi * t / weave_period);
  p.C = (Eigen::AngleAxisd(heading, Vec3::UnitZ()) * Eigen::AngleAxisd(pitch, Vec3::UnitX()) *
         Eigen::AngleAxisd(roll, Vec3::UnitY()))
            .toRotationMatrix();
  return p;
}

}  // namespace lps
