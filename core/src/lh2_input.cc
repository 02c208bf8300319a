#include <lps/lh2_input.h>

#include <algorithm>

namespace lps {

Lh2Input Lh2InputFromLog(const cflog::Log& log, const SiteConfig& site, const Body& body, bool use_corrected) {
  Lh2Input in;
  const std::vector<cflog::Revolution> revs = cflog::GroupRevolutions(log.angles, &in.groups);
  in.revolutions.reserve(revs.size());
  for (const auto& r : revs) {
    const FixedTransmitter* tx = site.FindTransmitter(r.basestation);
    if (!tx) {
      ++in.unknown_transmitter;
      continue;
    }
    AngleRevolution ar;
    ar.transmitter = r.basestation;
    const double t_log = 1e-6 * static_cast<double>(r.t_us);
    double tsum = 0;
    for (int s = 0; s < 4; ++s)
      for (int m = 0; m < 2; ++m) {
        if (!(r.mask[s] & (1 << m))) continue;
        if (s >= static_cast<int>(body.sensors.size())) {
          ++in.sensors_outside_body;
          continue;
        }
        AngleHit h;
        h.sensor = s;
        h.sweep = m;
        h.angle = use_corrected ? r.corrected[s][m] : r.angle[s][m];
        h.t = Lh2HitTime(*tx, t_log, site.log_latency_s, m, h.angle);
        tsum += h.t;
        ar.hits.push_back(h);
      }
    if (ar.hits.empty()) continue;
    ar.t = tsum / static_cast<double>(ar.hits.size());
    in.hits += static_cast<int64_t>(ar.hits.size());
    in.revolutions.push_back(std::move(ar));
  }
  std::stable_sort(in.revolutions.begin(), in.revolutions.end(),
                   [](const AngleRevolution& a, const AngleRevolution& b) { return a.t < b.t; });
  in.imu.reserve(log.imu.size());
  for (const auto& s : log.imu) in.imu.push_back({1e-6 * static_cast<double>(s.t_us), s.gyro_rad_s, s.acc_m_s2, true});
  return in;
}

std::vector<BodyEstimate> TrackBody(const Lh2Input& in, const SiteConfig& site, const Body& body,
                                    BodyTrackerStats* stats) {
  BodyTracker tracker(site, body);
  std::vector<BodyEstimate> out;
  out.reserve(in.revolutions.size());
  size_t g = 0;
  for (const auto& r : in.revolutions) {
    while (g < in.imu.size() && in.imu[g].t <= r.t) tracker.AddImu(in.imu[g++]);
    out.push_back(tracker.AddRevolution(r));
  }
  if (stats) *stats = tracker.stats();
  return out;
}

}  // namespace lps
