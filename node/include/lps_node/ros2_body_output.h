// ROS 2 output of the node's body mode (docs/bodies.md, docs/ros2.md): with
// node.ros2 on, every OK body pose is also published with ROS 2's wire
// types and names (idl/ros2/ros2_msgs.idl):
//   rt<ns>/<body name>/pose  geometry_msgs::msg::dds_::PoseWithCovarianceStamped_
//   rt/tf                    tf2_msgs::msg::dds_::TFMessage_, child frame = the body's name
// header.frame_id is ros2.frame_id (the navigation frame N); header.stamp
// the pose's instant mapped from the receiver clock to the host clock
// (HubClockMap, from each revolution's latest hit and the host time the node
// took it). The writers of every configured body are created up front.
#pragma once

#include <lps_node/body_core.h>
#include <lps_node/dds_common.h>
#include <lps_node/qos_watch.h>

#include <atomic>
#include <memory>
#include <string>
#include <vector>

namespace lps::node {

class QosWriterListener;

// <ns>/<name>/pose ("/" namespace: /<name>/pose).
std::string RosBodyPoseTopic(const Ros2Options& o, const std::string& body_name);

class Ros2BodyOutput {
 public:
  static std::unique_ptr<Ros2BodyOutput> Create(LpsParticipant* part, const NodeOptions& opt, const SiteConfig& site,
                                                QosWatch* qos, std::string* error);
  ~Ros2BodyOutput();

  // An OK pose (others are ignored: ROS 2 messages have no status). Called
  // from one thread (the angles listener); no allocation after a body's
  // first pose.
  void Publish(const BodyPoseOut& p);

  uint64_t poses_out() const { return poses_out_.load(std::memory_order_relaxed); }
  dds::DataWriter* pose_writer(int body_id) const;
  dds::DataWriter* tf_writer() const { return tf_writer_; }

 private:
  struct Slot;
  Ros2BodyOutput();
  Slot* Find(int body_id) const;

  std::vector<std::unique_ptr<Slot>> slots_;  // configuration order
  std::vector<std::unique_ptr<QosWriterListener>> listeners_;
  dds::DataWriter* tf_writer_ = nullptr;
  std::atomic<uint64_t> poses_out_{0};
  LogRateLimit fail_log_;
};

}  // namespace lps::node
