#include <lps/fixed_model.h>
#include <lps/lh2_sim.h>
#include <lps/so3.h>

#include <algorithm>
#include <cmath>
#include <random>

namespace lps {

BodyTrajectory ConstantTwist(const Pose& p0, const Vec3& v, const Vec3& w) {
  return [=](double t) {
    BodyMotion m;
    m.pose.C = so3::Exp(w * t) * p0.C;
    m.pose.T = p0.T + v * t;
    m.v = v;
    m.w = w;
    return m;
  };
}

BodyTrajectory CircleTrajectory(const Vec3& centre, double r, double speed) {
  return [=](double t) {
    const double om = speed / r, a = om * t;
    BodyMotion m;
    m.pose.T = centre + r * Vec3(std::cos(a), std::sin(a), 0.0);
    m.v = speed * Vec3(-std::sin(a), std::cos(a), 0.0);
    const double roll_amp = 0.2, roll_f = 1.3;
    const double roll = roll_amp * std::sin(roll_f * t);
    const Mat3 Cz = so3::Exp(Vec3(0, 0, a + kPi / 2));
    const Mat3 Cx = so3::Exp(Vec3(roll, 0, 0));
    m.pose.C = Cz * Cx;
    // w (N axes): d/dt (Cz Cx) (Cz Cx)^T = om e_z + Cz (roll' e_x).
    m.w = Vec3(0, 0, om) + Cz * Vec3(roll_amp * roll_f * std::cos(roll_f * t), 0, 0);
    return m;
  };
}

Lh2Input SimulateLh2(const SiteConfig& site, const Body& body, const BodyTrajectory& traj, const Lh2SimOptions& o) {
  Lh2Input in;
  std::mt19937 rng(o.seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<AngleRevolution> revs;
  for (size_t k = 0; k < site.transmitters.size(); ++k) {
    const FixedTransmitter& tx = site.transmitters[k];
    const double off = k < o.start_offset_s.size() ? o.start_offset_s[k] : 0.0037 * static_cast<double>(k);
    for (double start = off; start + tx.period_s <= o.duration_s; start += tx.period_s) {
      AngleRevolution rev;
      rev.transmitter = tx.id;
      double tsum = 0;
      const double log_error = o.revolution_time_sigma_s > 0 ? o.revolution_time_sigma_s * n01(rng) : 0.0;
      for (int s = 0; s < static_cast<int>(body.sensors.size()); ++s)
        for (int m = 0; m < 2; ++m) {
          // The instant the sweep reaches the sensor: t = start + (phase + alpha(t)) / omega.
          double t = start + tx.period_s * 0.5, alpha = 0;
          bool reach = true;
          for (int it = 0; it < 8; ++it) {
            const BodyMotion bm = traj(t);
            const Vec3 q = tx.pose.C.transpose() * (bm.pose.ToNav(body.sensors[s]) - tx.pose.T);
            if (!FixedInReach(tx, q, m) || !FixedAngle(tx, q, m, &alpha)) {
              reach = false;
              break;
            }
            t = start + WrapTwoPi(tx.sweep_phase[m] + alpha) / tx.Omega();
          }
          if (!reach) continue;
          AngleHit h;
          h.sensor = s;
          h.sweep = m;
          h.angle = alpha + o.sigma_rad * n01(rng);
          // The log gives the hit's instant only through the angle and the log time.
          h.t = Lh2HitTime(tx, start + tx.period_s + site.log_latency_s + log_error, site.log_latency_s, m, h.angle);
          tsum += h.t;
          rev.hits.push_back(h);
        }
      if (rev.hits.empty()) continue;
      rev.t = tsum / static_cast<double>(rev.hits.size());
      in.hits += static_cast<int64_t>(rev.hits.size());
      revs.push_back(std::move(rev));
    }
  }
  std::stable_sort(revs.begin(), revs.end(), [](const AngleRevolution& a, const AngleRevolution& b) { return a.t < b.t; });
  in.revolutions = std::move(revs);
  if (body.imu.present && o.gyro_rate_hz > 0)
    for (double t = 0; t < o.duration_s; t += 1.0 / o.gyro_rate_hz) {
      const BodyMotion bm = traj(t);
      ImuSample g;
      g.t = t;
      // Body-frame rate C^T w, in the IMU's frame.
      g.rate = body.imu.R_body_imu.transpose() * (bm.pose.C.transpose() * bm.w);
      // Specific force C^T (a - g), a by a central difference of v.
      const double h = 1e-4;
      const Vec3 acc = (traj(t + h).v - traj(t - h).v) / (2 * h);
      g.acc = body.imu.R_body_imu.transpose() * (bm.pose.C.transpose() * (acc - Vec3(0, 0, -9.80665)));
      g.has_acc = true;
      for (int a = 0; a < 3; ++a) g.rate[a] += o.gyro_sigma_rad_s * n01(rng);
      for (int a = 0; a < 3; ++a) g.acc[a] += o.acc_sigma * n01(rng);
      in.imu.push_back(g);
    }
  return in;
}

}  // namespace lps
