#include <lps_node/sim_source.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace lps::node {

SimSource::SimSource(const Config& cfg, const std::vector<int>& ids, const SimSourceOptions& o) : cfg_(cfg), opt_(o) {
  std::vector<const TransmitterConfig*> sel;
  if (ids.empty()) {
    for (const auto& t : cfg_.transmitters) sel.push_back(&t);
  } else {
    for (int id : ids) {
      const TransmitterConfig* t = cfg_.FindTransmitter(id);
      if (!t) throw std::invalid_argument("transmitter " + std::to_string(id) + " is not in the configuration");
      sel.push_back(t);
    }
  }
  const size_t n = sel.size();
  for (size_t i = 0; i < n; ++i) {
    Tx t;
    t.id = sel[i]->calib.id;
    t.period = sel[i]->calib.PeriodSeconds();
    CircleWeave cw;
    cw.speed = o.speed;
    if (o.weave_deg >= 0) cw.weave = o.weave_deg * kDeg;
    cw.phase = kTwoPi * static_cast<double>(i) / static_cast<double>(n);
    cw.radius = 1.5 - 0.3 * static_cast<double>(i % 3);
    t.traj = cw;
    SimOptions so;
    so.sigma = o.sigma_arcsec < 0 ? sel[i]->calib.sigma : o.sigma_arcsec * kArcsec;
    so.dropout = o.dropout;
    so.seed = o.seed * 1000003ULL + static_cast<uint64_t>(t.id);
    so.start_ns = o.start_ns;
    t.sim = std::make_unique<Simulator>(sel[i]->calib, cfg_.landmarks, so);
    tx_.push_back(std::move(t));
  }
}

size_t SimSource::Earliest() const {
  size_t best = 0;
  for (size_t i = 1; i < tx_.size(); ++i)
    if (NextTime(i) < NextTime(best)) best = i;
  return best;
}

std::vector<TimedRate> SimSource::GyroOfNext(size_t i, const GyroSimOptions& o) {
  Tx& t = tx_[i];
  const double tk = NextTime(i);
  GyroSimOptions g = o;
  g.seed = o.seed * 1000003ULL + static_cast<uint64_t>(t.id) * 7919ULL + static_cast<uint64_t>(t.k);
  std::vector<TimedRate> out = SimulateGyro(t.traj, tk, tk + t.period, opt_.start_ns, g);
  const int64_t last = t.gyro_last_ns;
  out.erase(std::remove_if(out.begin(), out.end(), [last](const TimedRate& r) { return r.t_ns <= last; }), out.end());
  if (!out.empty()) t.gyro_last_ns = out.back().t_ns;
  return out;
}

SimRevolution SimSource::Next(size_t i) {
  Tx& t = tx_[i];
  const double tk = NextTime(i);
  const int64_t t0 = opt_.start_ns + static_cast<int64_t>(std::llround(tk * 1e9));
  const Trajectory& traj = t.traj;
  SimRevolution r = t.sim->Revolution(t.k, t0, [&](double dt) { return traj(tk + dt); });
  r.transmitter_id = t.id;
  ++t.k;
  return r;
}

}  // namespace lps::node
