// Plain (DDS-free) forms of the node's inputs and outputs.
#pragma once

#include <lps/status.h>
#include <lps/timing.h>
#include <lps/types.h>

#include <cstdint>
#include <string>
#include <vector>

namespace lps::node {

// One Timing sample: one revolution of one transmitter.
struct TimingSample {
  int transmitter_id = 0;
  int64_t sweep = 0;
  int64_t source_stamp_ns = 0;  // host time the sample was published (0 = unknown)
  int64_t taken_ns = 0;         // host time the DDS listener had taken and converted it (0 = not through DDS)
  std::vector<TimingHit> hits;
};

// One Rate sample: gyro samples of one transmitter (topic <prefix>rate),
// hub clock, body frame (idl/lps.idl).
struct RateBatch {
  int transmitter_id = 0;
  int64_t source_stamp_ns = 0;
  std::vector<TimedRate> samples;
};

// One pose to publish (solved, failed, or rejected input).
struct PoseOut {
  int transmitter_id = 0;
  int64_t sweep = 0;
  int64_t source_stamp_ns = 0;
  int64_t taken_ns = 0;  // the TimingSample's taken_ns (the node's own latency: publish stamp - taken_ns)
  int64_t t0_ns = 0;
  SolveStatus status = SolveStatus::INTERNAL_ERROR;
  std::string message;
  std::string chain;
  Pose pose;
  Mat6 covariance = Mat6::Zero();
  double residual_rms_rad = 0;
  int receivers_used = 0;
  int hits_rejected = 0;  // SolveResult::hits_rejected: hits the tracker's gate left out (0 for the chain)
  int64_t solve_ns = 0;
  // The revolution's latest plane time (hub clock), for mapping t0 to the
  // host clock (HubClockMap; the ROS 2 stamps). 0 when not solved.
  int64_t last_hit_ns = 0;
  // The estimator's twist at the strobe (the tracker's, with its covariance
  // over (v, w)), when HasPose and the solve result had one.
  bool has_twist = false;
  Twist twist;
  Mat6 twist_covariance = Mat6::Zero();
};

// Where poses go (the DDS writer, or a test collector). Called from worker
// threads and from the DDS listener thread (rejections): must be thread-safe.
class PoseSink {
 public:
  virtual ~PoseSink() = default;
  virtual void Publish(const PoseOut& pose) = 0;
};

// Host wall clock (CLOCK_REALTIME), ns since the epoch: the *_stamp_ns fields.
int64_t HostNowNs();
// Steady (monotonic) clock, ns: arrivals, deadlines and pre-warm times inside the node.
int64_t SteadyNowNs();

}  // namespace lps::node
