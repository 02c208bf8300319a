#include <lps_node/dds_qos.h>
#include <lps_node/hub_clock.h>
#include <lps_node/ros2_body_output.h>
#include <lps_node/ros2_output.h>

#include <ros2_msgs.h>
#include <ros2_msgsPubSubTypes.h>

#include <spdlog/spdlog.h>

namespace lps::node {

namespace gm = geometry_msgs::msg::dds_;
namespace tm = tf2_msgs::msg::dds_;
using eprosima::fastrtps::types::ReturnCode_t;

std::string RosBodyPoseTopic(const Ros2Options& o, const std::string& body_name) {
  return (o.ns == "/" ? std::string() : o.ns) + "/" + body_name + "/pose";
}

struct Ros2BodyOutput::Slot {
  int id = 0;
  HubClockMap clock;
  dds::DataWriter* pose = nullptr;
  PoseOut as_pose;  // the body pose in the form the transmitter output's ToRos2 takes
  gm::PoseWithCovarianceStamped_ pose_msg;
  tm::TFMessage_ tf_msg;
};

Ros2BodyOutput::Ros2BodyOutput() = default;
Ros2BodyOutput::~Ros2BodyOutput() = default;  // the writers belong to the participant

std::unique_ptr<Ros2BodyOutput> Ros2BodyOutput::Create(LpsParticipant* part, const NodeOptions& opt,
                                                       const SiteConfig& site, QosWatch* qos, std::string* error) {
  std::unique_ptr<Ros2BodyOutput> o(new Ros2BodyOutput());
  auto* dp = part->participant();
  dds::TypeSupport pose_ts(new gm::PoseWithCovarianceStamped_PubSubType());
  dds::TypeSupport tf_ts(new tm::TFMessage_PubSubType());
  for (dds::TypeSupport* ts : {&pose_ts, &tf_ts})
    if (ts->register_type(dp) != ReturnCode_t::RETCODE_OK) {
      *error = "ROS 2: cannot register type " + ts->get_type_name();
      return nullptr;
    }
  auto writer = [&](const std::string& ros_topic, const dds::TypeSupport& ts,
                    const std::string& profile) -> dds::DataWriter* {
    const std::string name = Ros2Options::DdsTopic(ros_topic);
    dds::Topic* t = dp->create_topic(name, ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    if (!t) {
      *error = "ROS 2: cannot create topic " + name;
      return nullptr;
    }
    o->listeners_.push_back(std::make_unique<QosWriterListener>(qos, name + " writer"));
    return part->CreateWriter(t, profile, o->listeners_.back().get(),
                              dds::StatusMask::offered_incompatible_qos() << dds::StatusMask::publication_matched(),
                              error);
  };
  const Ros2Options& r = opt.ros2;
  for (const Body& b : site.bodies) {
    if (b.name.empty() || b.name == r.frame_id) {
      *error = "ROS 2: body " + std::to_string(b.id) + " needs a name other than '" + r.frame_id +
               "' (its topic and tf frame)";
      return nullptr;
    }
    auto s = std::make_unique<Slot>();
    s->id = b.id;
    s->pose = writer(RosBodyPoseTopic(r, b.name), pose_ts, opt.profiles.ros2_writer);
    if (!s->pose) return nullptr;
    s->pose_msg.header().frame_id(r.frame_id);
    s->tf_msg.transforms().resize(1);
    s->tf_msg.transforms()[0].header().frame_id(r.frame_id);
    s->tf_msg.transforms()[0].child_frame_id(b.name);
    spdlog::info("ROS 2: body {} on {} (PoseWithCovarianceStamped), /tf {} -> {}", b.id, RosBodyPoseTopic(r, b.name),
                 r.frame_id, b.name);
    o->slots_.push_back(std::move(s));
  }
  o->tf_writer_ = writer("/tf", tf_ts, opt.profiles.ros2_tf_writer);
  if (!o->tf_writer_) return nullptr;
  return o;
}

Ros2BodyOutput::Slot* Ros2BodyOutput::Find(int body_id) const {
  for (const auto& s : slots_)
    if (s->id == body_id) return s.get();
  return nullptr;
}

dds::DataWriter* Ros2BodyOutput::pose_writer(int body_id) const {
  const Slot* s = Find(body_id);
  return s ? s->pose : nullptr;
}

void Ros2BodyOutput::Publish(const BodyPoseOut& p) {
  if (p.status != SolveStatus::OK || !p.has_pose) return;
  Slot* s = Find(p.body_id);
  if (!s) return;  // BodyCore gives poses of configured bodies only
  s->clock.Observe(p.last_hit_ns, p.taken_ns > 0 ? p.taken_ns : HostNowNs());
  const int64_t stamp = s->clock.ToHost(p.t_ns);
  s->as_pose.pose = p.pose;
  s->as_pose.covariance = p.cov;
  ToRos2(s->as_pose, stamp, &s->pose_msg);
  ToRos2Tf(s->as_pose, stamp, &s->tf_msg);
  bool ok = s->pose->write(&s->pose_msg);
  ok &= tf_writer_->write(&s->tf_msg);
  poses_out_.fetch_add(1, std::memory_order_relaxed);
  if (!ok && fail_log_.Allow(SteadyNowNs()))
    spdlog::warn("ROS 2: body {} revolution {}: a write failed", p.body_id, p.revolution);
}

}  // namespace lps::node
