// sensor_msgs/Imu as the tracker's angular-rate input
// (docs/ros2.md "IMU input"). With `node.ros2` on and `ros2.imu_input: true`
// (the default), the node reads, for each transmitter it serves,
//   rt<ns>/tx<id>/imu   sensor_msgs::msg::dds_::Imu_
// and hands each message's angular_velocity to NodeCore::OnRate, exactly like
// a sample of the native lps/rate topic (same checks, same health counters).
//
// Two conversions, because a ROS 2 IMU speaks ROS 2's conventions:
//  - Time. header.stamp is on the host clock; the tracker works on the
//    receiver hub's clock. The node already maps hub -> host for its ROS 2
//    output (HubClockMap, host = hub + offset); the IMU input uses the same
//    offset backwards (hub = stamp - offset), so a pose and an IMU sample
//    with the same ROS stamp are the same instant to the tracker. The offset
//    exists after the transmitter's first OK pose; samples before it are
//    counted as unused (rate_samples_unused), as the native input counts
//    samples before the first revolution. The map's estimate includes the
//    smallest delay between a revolution's last hit and the node taking it
//    (sub-millisecond on one host): IMU samples are placed that much early.
//  - Frame. angular_velocity must be in the transmitter's body frame: the
//    node has no TF tree. header.frame_id must be the transmitter's ROS 2
//    child frame (ros2.child_frame_id, e.g. lps_tx1); any other frame is
//    rejected, counted (rate_samples_rejected) and logged, rate-limited.
// The message's covariances and orientation are not used: the tracker's
// gyro noise is tracking.tracker.gyro_sigma.
#pragma once

#include <lps/timing.h>
#include <lps_node/dds_common.h>
#include <lps_node/health.h>
#include <lps_node/qos_watch.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace sensor_msgs::msg::dds_ {
class Imu_;
}  // namespace sensor_msgs::msg::dds_

namespace lps::node {

class NodeCore;
class Ros2Output;

enum class ImuVerdict {
  OK,            // converted: goes to NodeCore::OnRate (which checks the values)
  NO_HUB_CLOCK,  // before the transmitter's first OK pose: counted as unused
  WRONG_FRAME,   // header.frame_id is not the transmitter's frame: rejected
  BAD_STAMP,     // header.stamp.nanosec >= 1e9: rejected
};
const char* ToString(ImuVerdict v);

// One message -> one gyro sample on the hub clock, without DDS (tests).
// host_minus_hub_ns is HostMinusHub's offset (ignored without a clock).
// Anything but OK leaves *out unchanged and says why in *why.
ImuVerdict FromRos2Imu(const sensor_msgs::msg::dds_::Imu_& m, const std::string& frame_id, bool have_clock,
                       int64_t host_minus_hub_ns, TimedRate* out, std::string* why);

class Ros2ImuInput {
 public:
  // Creates a reader per transmitter of opt.ros2.transmitter_ids (profile
  // opt.profiles.ros2_imu_reader, or BEST_EFFORT KEEP_LAST 64 without it).
  // `clocks` gives the hub-clock offsets and must outlive this object; so
  // must `core` and `qos`. nullptr with *error on failure.
  static std::unique_ptr<Ros2ImuInput> Create(LpsParticipant* part, const NodeOptions& opt, const Ros2Output* clocks,
                                              NodeCore* core, QosWatch* qos, std::string* error);
  ~Ros2ImuInput();  // deletes the readers (waits for a running callback) before the listeners go, then the topics

  dds::DataReader* reader(int id) const;  // for tests; nullptr if none

 private:
  class Listener;
  Ros2ImuInput() = default;
  LpsParticipant* part_ = nullptr;
  std::vector<std::unique_ptr<Listener>> listeners_;
  std::vector<std::pair<int, dds::DataReader*>> readers_;
  std::vector<dds::Topic*> topics_;
};

}  // namespace lps::node
