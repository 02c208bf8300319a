// The node's ROS 2 output (docs/ros2.md): with `node.ros2` on,
// every OK pose is also published with ROS 2's wire types and names
// (idl/ros2/ros2_msgs.idl), so a ROS 2 node subscribes without a bridge:
//   rt<ns>/tx<id>/pose   geometry_msgs::msg::dds_::PoseWithCovarianceStamped_
//   rt<ns>/tx<id>/twist  geometry_msgs::msg::dds_::TwistWithCovarianceStamped_ (when the estimator has a twist)
//   rt/tf                tf2_msgs::msg::dds_::TFMessage_ (publish_tf)
// header.stamp is the strobe instant t0 mapped to the host clock
// (HubClockMap), header.frame_id the navigation frame N (ros2.frame_id).
// The writers of every configured transmitter are created up front (never
// on the pose path); a transmitter added by a reload gets its ROS 2 topics
// at the next restart (logged once).
#pragma once

#include <lps_node/dds_common.h>
#include <lps_node/hub_clock.h>
#include <lps_node/qos_watch.h>

#include <atomic>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

namespace geometry_msgs::msg::dds_ {
class PoseWithCovarianceStamped_;
class TwistWithCovarianceStamped_;
}  // namespace geometry_msgs::msg::dds_
namespace tf2_msgs::msg::dds_ {
class TFMessage_;
}  // namespace tf2_msgs::msg::dds_

namespace lps::node {

// The ROS 2 messages of one pose, filled without DDS (tests check them).
// stamp_ns: host ns since the epoch -> builtin_interfaces/Time.
void ToRos2(const PoseOut& p, int64_t stamp_ns, geometry_msgs::msg::dds_::PoseWithCovarianceStamped_* m);
void ToRos2(const PoseOut& p, int64_t stamp_ns, geometry_msgs::msg::dds_::TwistWithCovarianceStamped_* m);
void ToRos2Tf(const PoseOut& p, int64_t stamp_ns, tf2_msgs::msg::dds_::TFMessage_* m);  // transforms[0]

class Ros2Output {
 public:
  // Registers the ROS 2 types, creates the topics and writers (profiles
  // opt.profiles.ros2_writer / ros2_tf_writer). `qos` gets their
  // incompatible-QoS events. nullptr with *error on failure.
  static std::unique_ptr<Ros2Output> Create(LpsParticipant* part, const NodeOptions& opt, QosWatch* qos,
                                            std::string* error);
  ~Ros2Output();

  // An OK pose (others are ignored: ROS 2 messages have no status).
  // Thread-safe; no allocation after a transmitter's first pose.
  void Publish(const PoseOut& p);

  uint64_t poses_out() const { return poses_out_.load(std::memory_order_relaxed); }
  // The transmitter's hub-clock map (host minus hub, ns) once its first OK
  // pose has been published; false before. Thread-safe, lock-free (the IMU
  // input maps ROS stamps back to the hub clock with it).
  bool HostMinusHub(int id, int64_t* offset_ns) const;
  // The writers, for tests (nullptr if none).
  dds::DataWriter* pose_writer(int id) const;
  dds::DataWriter* twist_writer(int id) const;
  dds::DataWriter* tf_writer() const { return tf_writer_; }

 private:
  class QosListener;
  struct Slot;
  Ros2Output();
  Slot* Find(int id) const;

  Ros2Options opt_;
  std::vector<std::unique_ptr<Slot>> slots_;  // sorted by id, fixed after Create
  std::vector<std::unique_ptr<QosListener>> listeners_;
  dds::DataWriter* tf_writer_ = nullptr;
  std::atomic<uint64_t> poses_out_{0};
  LogRateLimit unknown_log_, fail_log_;
};

}  // namespace lps::node
