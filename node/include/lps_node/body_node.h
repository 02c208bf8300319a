// DDS side of the node's body mode (docs/bodies.md "In the node"): a
// participant whose configuration is a site of fixed transmitters reads
// <prefix>angles (lps::msg::Angles), runs each sample through a BodyCore on
// the reader's listener thread, and writes every resulting pose on
// <prefix>body_pose (lps::msg::BodyPose; keyed by body, hence not lps/pose,
// which is keyed by transmitter). With node.ros2 on, each OK pose also goes
// out as ROS 2 messages (Ros2BodyOutput).
//
// QoS: the angles reader and writer use the timing profiles
// (node.profiles.timing_reader / timing_writer), the body pose writer and
// reader the pose profiles (pose_writer / pose_reader): the same traffic
// shape, one sample per revolution per key.
//
// Order: Create() (participant, writers) -> StartInput() (reader; samples
// flow) -> StopInput() -> destroy.
#pragma once

#include <lps_node/body_core.h>
#include <lps_node/dds_common.h>
#include <lps_node/qos_watch.h>

#include <atomic>
#include <memory>
#include <string>

namespace lps::node {

class Ros2BodyOutput;
class QosWriterListener;

// Wire conversions (idl/lps.idl Angles, BodyPose).
void FromMsg(const msg::Angles& m, AnglesSample* s);
void ToMsg(const AnglesSample& s, msg::Angles* m);  // at most MAX_HITS hits
void ToMsg(const BodyPoseOut& p, int64_t stamp_ns, msg::BodyPose* m);

// Topic names: <prefix>angles, <prefix>body_pose.
inline std::string AnglesTopic(const NodeOptions& opt) { return opt.topic_prefix + "angles"; }
inline std::string BodyPoseTopic(const NodeOptions& opt) { return opt.topic_prefix + "body_pose"; }

// The Angles and BodyPose topics on a participant (types registered).
// nullptr topics with *error on failure.
struct BodyTopics {
  dds::Topic* angles = nullptr;
  dds::Topic* body_pose = nullptr;
};
bool CreateBodyTopics(LpsParticipant* part, const NodeOptions& opt, BodyTopics* t, std::string* error);

class BodyNode {
 public:
  static std::unique_ptr<BodyNode> Create(const NodeOptions& opt, SiteConfig site, std::string* error);
  ~BodyNode();

  bool StartInput(std::string* error);
  void StopInput();

  const BodyCore& core() const { return *core_; }
  uint64_t pose_writes_failed() const { return pose_writes_failed_.load(std::memory_order_relaxed); }
  dds::DataWriter* pose_writer() { return pose_writer_; }
  dds::DataReader* angles_reader() { return angles_reader_; }
  Ros2BodyOutput* ros2() { return ros2_.get(); }
  QosWatch& qos() { return qos_; }

 private:
  class AnglesListener;
  BodyNode() = default;
  // One sample, on the listener thread: the core, then the writers.
  void OnSample(const AnglesSample& s);

  NodeOptions opt_;
  std::unique_ptr<LpsParticipant> part_;
  BodyTopics topics_;
  std::unique_ptr<BodyCore> core_;
  QosWatch qos_;
  std::unique_ptr<AnglesListener> listener_;
  std::unique_ptr<QosWriterListener> writer_listener_;
  dds::DataReader* angles_reader_ = nullptr;
  dds::DataWriter* pose_writer_ = nullptr;
  std::unique_ptr<Ros2BodyOutput> ros2_;
  msg::BodyPose pose_msg_;  // the listener thread's
  std::atomic<uint64_t> pose_writes_failed_{0};
  LogRateLimit write_fail_log_;
};

}  // namespace lps::node
