#include <lps/model.h>
#include <lps/simulator.h>

#include <algorithm>
#include <cmath>

namespace lps {

Simulator::Simulator(const TransmitterCalibration& cal, const LandmarkMap& map, const SimOptions& opt)
    : cal_(cal), map_(map), opt_(opt), rng_(opt.seed) {}

namespace {

// Hits of plane `pl` on nav point `L` with instants in [0, period) after the
// strobe, for a pose moving as pose_at(t): the fixed points of
// theta = hit(pose(theta / omega)) on the branches of the frozen hit angle at
// the strobe minus, plus and plus two pi, so that a hit that motion carries
// across a strobe is found in the revolution it belongs to (turning
// anticlockwise, a receiver is swept slightly more often than once per
// revolution; clockwise, slightly less). Returns the number of hits (0, 1 or
// 2) in th[], in increasing order.
// Without `across`, only the branch of the frozen angle itself.
int MovingHits(const TransmitterCalibration& cal, const Plane& pl, const Vec3& L,
               const std::function<Pose(double)>& pose_at, const Pose& at_strobe, bool across, double th[2]) {
  int n = 0;
  auto h0 = HitAngle(pl, at_strobe.ToBody(L));
  if (!h0) return 0;
  for (int k = across ? -1 : 0; k <= (across ? 1 : 0); ++k) {
    double t = *h0 + k * kTwoPi;
    bool converged = false;
    for (int it = 0; it < 30; ++it) {
      auto h = HitAngle(pl, pose_at(t / cal.omega).ToBody(L));
      if (!h) break;
      // The branch closest to the current value (the hit angle is defined modulo one turn).
      const double next = t + WrapPi(*h - t);
      const double change = std::fabs(next - t);
      t = next;
      if (change < 1e-13) {
        converged = true;
        break;
      }
    }
    if (!converged || !(t >= 0 && t < kTwoPi)) continue;
    bool dup = false;
    for (int i = 0; i < n; ++i) dup |= std::fabs(th[i] - t) < 1e-9;
    if (dup) continue;
    if (n < 2) th[n++] = t;
  }
  if (n == 2 && th[1] < th[0]) std::swap(th[0], th[1]);
  return n;
}

}  // namespace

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
    double out_off[2] = {0, 0};
    if (opt_.outlier_probability > 0) {
      for (int m = 0; m < 2; ++m) {
        const bool is_out = uni(rng_) < opt_.outlier_probability;
        const double sign = uni(rng_) < 0.5 ? -1.0 : 1.0;
        if (is_out) out_off[m] = sign * opt_.outlier_magnitude;
      }
    }
    auto a = HitAngles(cal_, rev.truth.ToBody(lm.p));
    if (!a || occluded) continue;
    double th[2][2] = {{(*a)[0], 0}, {(*a)[1], 0}};
    int count[2] = {1, 1};
    if (!opt_.freeze_pose) {
      // Each hit at the pose of its own instant.
      for (int m = 0; m < 2; ++m)
        count[m] = MovingHits(cal_, cal_.planes[m], lm.p, pose_at, rev.truth, opt_.hits_across_strobe, th[m]);
      if (count[0] == 0 || count[1] == 0) {
        ++rev.crossing_missing;
        continue;
      }
      if (count[0] == 2 || count[1] == 2) ++rev.crossing_double;
    }
    const double nz[2] = {n1, n2};
    int64_t times[2][2] = {{0, 0}, {0, 0}};
    for (int m = 0; m < 2; ++m) {
      if (out_off[m] != 0) ++rev.outliers;
      for (int j = 0; j < count[m]; ++j) {
        const double theta = WrapTwoPi(th[m][j] + opt_.sigma * nz[m] + out_off[m]);
        int64_t dt = static_cast<int64_t>(std::llround(theta / cal_.omega * 1e9));
        if (static_cast<double>(dt) >= period_ns) dt = static_cast<int64_t>(std::floor(period_ns));
        if (static_cast<double>(dt) >= period_ns) dt -= 1;
        times[m][j] = t0 + dt;
      }
    }
    const int rows = std::max(count[0], count[1]);
    for (int j = 0; j < rows; ++j) {
      TimingHit hit;
      hit.receiver_id = lm.id;
      hit.t0 = t0;
      hit.t1 = times[0][std::min(j, count[0] - 1)];
      hit.t2 = times[1][std::min(j, count[1] - 1)];
      rev.hits.push_back(hit);
    }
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

Vec3 BodyRate(const Trajectory& traj, double t) {
  const double h = 1e-5;
  const Mat3 Ca = traj(t - h).C, Cb = traj(t + h).C;
  const Vec3 wn = so3::Log(Cb * Ca.transpose()) / (2 * h);
  return traj(t).C.transpose() * wn;
}

std::vector<TimedRate> SimulateGyro(const Trajectory& traj, double t_begin_s, double t_end_s, int64_t start_ns,
                                    const GyroSimOptions& o) {
  std::vector<TimedRate> out;
  if (!(o.rate_hz > 0) || !(t_end_s > t_begin_s)) return out;
  std::mt19937_64 rng(o.seed * 7919 + 17);
  std::normal_distribution<double> n01(0.0, 1.0);
  const Vec3 bias = o.bias * Vec3(2, -1, 2) / 3.0;
  for (double k = std::ceil(t_begin_s * o.rate_hz - 1e-9); k / o.rate_hz < t_end_s - 1e-12; k += 1) {
    const double t = k / o.rate_hz;
    TimedRate r;
    r.t_ns = start_ns + static_cast<int64_t>(std::llround(t * 1e9));
    r.w = BodyRate(traj, t) + bias;
    for (int a = 0; a < 3; ++a) r.w[a] += o.sigma * n01(rng);
    out.push_back(r);
  }
  return out;
}

}  // namespace lps
