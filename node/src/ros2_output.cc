#include <lps_node/dds_qos.h>
#include <lps_node/ros2_output.h>

#include <ros2_msgs.h>
#include <ros2_msgsPubSubTypes.h>

#include <spdlog/spdlog.h>

#include <algorithm>

namespace lps::node {

namespace gm = geometry_msgs::msg::dds_;
namespace tm = tf2_msgs::msg::dds_;
using eprosima::fastrtps::types::ReturnCode_t;

namespace {

void Stamp(int64_t ns, builtin_interfaces::msg::dds_::Time_* t) {
  int64_t s = ns / 1'000'000'000, r = ns % 1'000'000'000;
  if (r < 0) r += 1'000'000'000, --s;
  t->sec(static_cast<int32_t>(s));
  t->nanosec(static_cast<uint32_t>(r));
}

void Quat(const Pose& p, gm::Quaternion_* q) {
  const Eigen::Quaterniond e = p.Quaternion();
  q->x(e.x());
  q->y(e.y());
  q->z(e.z());
  q->w(e.w());
}

void Cov(const Mat6& c, std::array<double, 36>* out) {
  for (int r = 0; r < 6; ++r)
    for (int k = 0; k < 6; ++k) (*out)[static_cast<size_t>(6 * r + k)] = c(r, k);
}

}  // namespace

void ToRos2(const PoseOut& p, int64_t stamp_ns, gm::PoseWithCovarianceStamped_* m) {
  Stamp(stamp_ns, &m->header().stamp());
  gm::Pose_& q = m->pose().pose();
  q.position().x(p.pose.T.x());
  q.position().y(p.pose.T.y());
  q.position().z(p.pose.T.z());
  Quat(p.pose, &q.orientation());
  // docs/model.md: (x, y, z, rx, ry, rz) with the rotation about the fixed
  // axes of N (= frame_id), row-major: ROS's order, copied as it is.
  Cov(p.covariance, &m->pose().covariance());
}

void ToRos2(const PoseOut& p, int64_t stamp_ns, gm::TwistWithCovarianceStamped_* m) {
  Stamp(stamp_ns, &m->header().stamp());
  gm::Twist_& t = m->twist().twist();
  t.linear().x(p.twist.v.x());
  t.linear().y(p.twist.v.y());
  t.linear().z(p.twist.v.z());
  t.angular().x(p.twist.w.x());
  t.angular().y(p.twist.w.y());
  t.angular().z(p.twist.w.z());
  Cov(p.twist_covariance, &m->twist().covariance());
}

void ToRos2Tf(const PoseOut& p, int64_t stamp_ns, tm::TFMessage_* m) {
  if (m->transforms().empty()) m->transforms().resize(1);
  gm::TransformStamped_& t = m->transforms()[0];
  Stamp(stamp_ns, &t.header().stamp());
  t.transform().translation().x(p.pose.T.x());
  t.transform().translation().y(p.pose.T.y());
  t.transform().translation().z(p.pose.T.z());
  Quat(p.pose, &t.transform().rotation());
}

class Ros2Output::QosListener : public QosWriterListener {
 public:
  using QosWriterListener::QosWriterListener;
};

struct Ros2Output::Slot {
  int id = 0;
  std::mutex m;  // the messages and the clock map (a transmitter's poses come from one thread; a reload may overlap)
  HubClockMap clock;
  // clock.offset_ns() for readers that do not take m (HostMinusHub).
  std::atomic<int64_t> offset_ns{0};
  std::atomic<bool> have_clock{false};
  dds::DataWriter* pose = nullptr;
  dds::DataWriter* twist = nullptr;
  gm::PoseWithCovarianceStamped_ pose_msg;
  gm::TwistWithCovarianceStamped_ twist_msg;
  tm::TFMessage_ tf_msg;
};

Ros2Output::Ros2Output() = default;
Ros2Output::~Ros2Output() = default;  // the writers belong to the participant (deleted with it)

std::unique_ptr<Ros2Output> Ros2Output::Create(LpsParticipant* part, const NodeOptions& opt, QosWatch* qos,
                                               std::string* error) {
  std::unique_ptr<Ros2Output> o(new Ros2Output());
  o->opt_ = opt.ros2;
  auto* dp = part->participant();
  dds::TypeSupport pose_ts(new gm::PoseWithCovarianceStamped_PubSubType());
  dds::TypeSupport twist_ts(new gm::TwistWithCovarianceStamped_PubSubType());
  dds::TypeSupport tf_ts(new tm::TFMessage_PubSubType());
  for (dds::TypeSupport* ts : {&pose_ts, &twist_ts, &tf_ts})
    if (ts->register_type(dp) != ReturnCode_t::RETCODE_OK) {
      *error = "cannot register type " + ts->get_type_name();
      return nullptr;
    }
  auto writer = [&](const std::string& ros_topic, const dds::TypeSupport& ts,
                    const std::string& profile) -> dds::DataWriter* {
    const std::string name = Ros2Options::DdsTopic(ros_topic);
    dds::Topic* t = dp->create_topic(name, ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    if (!t) {
      *error = "cannot create topic " + name;
      return nullptr;
    }
    o->listeners_.push_back(std::make_unique<QosListener>(qos, name + " writer"));
    return part->CreateWriter(t, profile, o->listeners_.back().get(),
                              dds::StatusMask::offered_incompatible_qos() << dds::StatusMask::publication_matched(),
                              error);
  };
  std::vector<int> ids = o->opt_.transmitter_ids;
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  for (int id : ids) {
    auto s = std::make_unique<Slot>();
    s->id = id;
    s->pose = writer(o->opt_.RosPoseTopic(id), pose_ts, opt.profiles.ros2_writer);
    if (!s->pose) return nullptr;
    if (o->opt_.publish_twist) {
      s->twist = writer(o->opt_.RosTwistTopic(id), twist_ts, opt.profiles.ros2_writer);
      if (!s->twist) return nullptr;
    }
    s->pose_msg.header().frame_id(o->opt_.frame_id);
    s->twist_msg.header().frame_id(o->opt_.frame_id);
    s->tf_msg.transforms().resize(1);
    s->tf_msg.transforms()[0].header().frame_id(o->opt_.frame_id);
    s->tf_msg.transforms()[0].child_frame_id(o->opt_.ChildFrame(id));
    spdlog::info("ROS 2: transmitter {} on {} (PoseWithCovarianceStamped){}", id, o->opt_.RosPoseTopic(id),
                 o->opt_.publish_twist ? ", " + o->opt_.RosTwistTopic(id) + " (TwistWithCovarianceStamped)" : "");
    o->slots_.push_back(std::move(s));
  }
  if (o->opt_.publish_tf) {
    o->tf_writer_ = writer("/tf", tf_ts, opt.profiles.ros2_tf_writer);
    if (!o->tf_writer_) return nullptr;
    spdlog::info("ROS 2: /tf from {} to {}", o->opt_.frame_id, o->opt_.ChildFrame(ids.empty() ? 0 : ids[0]));
  }
  return o;
}

Ros2Output::Slot* Ros2Output::Find(int id) const {
  auto it = std::lower_bound(slots_.begin(), slots_.end(), id, [](const auto& s, int v) { return s->id < v; });
  return it != slots_.end() && (*it)->id == id ? it->get() : nullptr;
}

dds::DataWriter* Ros2Output::pose_writer(int id) const {
  const Slot* s = Find(id);
  return s ? s->pose : nullptr;
}
bool Ros2Output::HostMinusHub(int id, int64_t* offset_ns) const {
  const Slot* s = Find(id);
  if (!s || !s->have_clock.load(std::memory_order_acquire)) return false;
  *offset_ns = s->offset_ns.load(std::memory_order_relaxed);
  return true;
}

dds::DataWriter* Ros2Output::twist_writer(int id) const {
  const Slot* s = Find(id);
  return s ? s->twist : nullptr;
}

void Ros2Output::Publish(const PoseOut& p) {
  if (p.status != SolveStatus::OK) return;
  Slot* s = Find(p.transmitter_id);
  if (!s) {
    if (unknown_log_.Allow(SteadyNowNs()))
      spdlog::warn("ROS 2: transmitter {} has no ROS 2 topics (added by a reload?): restart the node to publish it",
                   p.transmitter_id);
    return;
  }
  std::lock_guard<std::mutex> l(s->m);
  if (p.last_hit_ns > 0) s->clock.Observe(p.last_hit_ns, p.taken_ns > 0 ? p.taken_ns : HostNowNs());
  if (!s->clock.have()) return;  // no hub time to map yet
  s->offset_ns.store(s->clock.offset_ns(), std::memory_order_relaxed);
  s->have_clock.store(true, std::memory_order_release);
  const int64_t stamp = s->clock.ToHost(p.t0_ns);
  bool ok = true;
  ToRos2(p, stamp, &s->pose_msg);
  ok &= s->pose->write(&s->pose_msg);
  if (s->twist && p.has_twist) {
    ToRos2(p, stamp, &s->twist_msg);
    ok &= s->twist->write(&s->twist_msg);
  }
  if (tf_writer_) {
    ToRos2Tf(p, stamp, &s->tf_msg);
    ok &= tf_writer_->write(&s->tf_msg);
  }
  poses_out_.fetch_add(1, std::memory_order_relaxed);
  if (!ok && fail_log_.Allow(SteadyNowNs()))
    spdlog::warn("ROS 2: transmitter {} sweep {}: a write failed", p.transmitter_id, p.sweep);
}

}  // namespace lps::node
