// Simulated revolutions of one or many transmitters moving along
// trajectories (lps::CircleWeave, one per transmitter, spread around the
// working volume), on a common hub clock, for lps_sim_pub and the tests.
#pragma once

#include <lps/config.h>
#include <lps/simulator.h>

#include <climits>
#include <memory>
#include <vector>

namespace lps::node {

struct SimSourceOptions {
  uint64_t seed = 1;
  double sigma_arcsec = -1;  // < 0: each transmitter's calibrated sigma
  double speed = 0.2;        // m/s along the trajectory
  double weave_deg = -1;     // heading weave amplitude (period 6 s); < 0: CircleWeave's default
  double dropout = 0.0;
  int64_t start_ns = 1700000000000000000LL;  // hub clock at t = 0
};

class SimSource {
 public:
  // ids: transmitters of cfg to simulate (empty = all). Keeps a copy of cfg.
  SimSource(const Config& cfg, const std::vector<int>& ids, const SimSourceOptions& o);

  size_t size() const { return tx_.size(); }
  int id(size_t i) const { return tx_[i].id; }
  double period_s(size_t i) const { return tx_[i].period; }
  // Seconds after t = 0 of the strobe of transmitter i's next revolution.
  double NextTime(size_t i) const { return static_cast<double>(tx_[i].k) * tx_[i].period; }
  // Index of the transmitter whose next revolution comes first.
  size_t Earliest() const;
  // Generates transmitter i's next revolution and advances it.
  SimRevolution Next(size_t i);
  // The gyro of transmitter i's next revolution (call before Next(i)):
  // samples on o.rate_hz's grid in [its strobe, the next strobe), each
  // sample once across consecutive calls (floating-point windows can share
  // their boundary sample); noise seeded by o.seed, the id and the revolution.
  std::vector<TimedRate> GyroOfNext(size_t i, const GyroSimOptions& o);
  const Trajectory& trajectory(size_t i) const { return tx_[i].traj; }

 private:
  struct Tx {
    int id;
    double period;
    int64_t k = 0;
    int64_t gyro_last_ns = INT64_MIN;  // newest gyro sample given out (GyroOfNext)
    Trajectory traj;
    std::unique_ptr<Simulator> sim;
  };
  Config cfg_;
  SimSourceOptions opt_;
  std::vector<Tx> tx_;
};

}  // namespace lps::node
