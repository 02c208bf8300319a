#include <lps_node/body_node.h>
#include <lps_node/dds_qos.h>
#include <lps_node/ros2_body_output.h>

#include <spdlog/spdlog.h>

#include <algorithm>
#include <mutex>

namespace lps::node {

using eprosima::fastrtps::types::ReturnCode_t;

void FromMsg(const msg::Angles& m, AnglesSample* s) {
  s->body_id = m.body_id();
  s->transmitter_id = m.transmitter_id();
  s->revolution = m.revolution();
  s->source_stamp_ns = m.source_stamp_ns();
  s->hits.resize(m.hits().size());
  for (size_t i = 0; i < m.hits().size(); ++i) {
    const msg::AngleHit& h = m.hits()[i];
    s->hits[i] = AnglesHitIn{h.sensor(), h.sweep(), h.angle_rad(), h.t_ns()};
  }
}

void ToMsg(const AnglesSample& s, msg::Angles* m) {
  m->body_id(s.body_id);
  m->transmitter_id(s.transmitter_id);
  m->revolution(s.revolution);
  m->source_stamp_ns(s.source_stamp_ns);
  const size_t n = std::min<size_t>(s.hits.size(), msg::MAX_HITS);
  m->hits().resize(n);
  for (size_t i = 0; i < n; ++i) {
    msg::AngleHit& h = m->hits()[i];
    h.sensor(s.hits[i].sensor);
    h.sweep(s.hits[i].sweep);
    h.angle_rad(s.hits[i].angle_rad);
    h.t_ns(s.hits[i].t_ns);
  }
}

void ToMsg(const BodyPoseOut& p, int64_t stamp_ns, msg::BodyPose* m) {
  m->body_id(p.body_id);
  m->transmitter_id(p.transmitter_id);
  m->t_ns(p.t_ns);
  m->stamp_ns(stamp_ns);
  m->source_stamp_ns(p.source_stamp_ns);
  m->status(static_cast<msg::PoseStatus>(static_cast<uint32_t>(p.status)));
  m->message(p.message.c_str());
  m->position().x(p.pose.T.x());
  m->position().y(p.pose.T.y());
  m->position().z(p.pose.T.z());
  const Eigen::Quaterniond q = p.pose.Quaternion();
  m->orientation().w(q.w());
  m->orientation().x(q.x());
  m->orientation().y(q.y());
  m->orientation().z(q.z());
  m->velocity().x(p.v.x());
  m->velocity().y(p.v.y());
  m->velocity().z(p.v.z());
  m->angular_velocity().x(p.w.x());
  m->angular_velocity().y(p.w.y());
  m->angular_velocity().z(p.w.z());
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) m->covariance()[static_cast<size_t>(6 * r + c)] = p.cov(r, c);
  m->hits_used(p.hits_used);
  m->hits_rejected(p.hits_rejected);
}

bool CreateBodyTopics(LpsParticipant* part, const NodeOptions& opt, BodyTopics* t, std::string* error) {
  auto* dp = part->participant();
  dds::TypeSupport angles_ts(new msg::AnglesPubSubType());
  dds::TypeSupport pose_ts(new msg::BodyPosePubSubType());
  for (dds::TypeSupport* ts : {&angles_ts, &pose_ts})
    if (ts->register_type(dp) != ReturnCode_t::RETCODE_OK) {
      *error = "cannot register type " + ts->get_type_name();
      return false;
    }
  t->angles = dp->create_topic(AnglesTopic(opt), angles_ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
  t->body_pose = dp->create_topic(BodyPoseTopic(opt), pose_ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
  if (!t->angles || !t->body_pose) {
    *error = "cannot create topic " + (t->angles ? BodyPoseTopic(opt) : AnglesTopic(opt));
    return false;
  }
  return true;
}

class BodyNode::AnglesListener : public dds::DataReaderListener {
 public:
  AnglesListener(BodyNode* n, std::string topic) : n_(n), topic_(std::move(topic)) {
    msg_.hits().reserve(msg::MAX_HITS);
    sample_.hits.reserve(msg::MAX_HITS);
  }
  void on_data_available(dds::DataReader* r) override {
    // One sample at a time through msg_, sample_ and the core, whichever
    // transport thread delivers it.
    std::lock_guard<std::mutex> l(m_);
    dds::SampleInfo info;
    while (r->take_next_sample(&msg_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      FromMsg(msg_, &sample_);
      sample_.taken_ns = HostNowNs();
      n_->OnSample(sample_);
    }
  }
  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& st) override {
    spdlog::info("{} reader: {} writer(s) matched", topic_, st.current_count);
  }
  void on_requested_incompatible_qos(dds::DataReader*, const dds::RequestedIncompatibleQosStatus& st) override {
    ReportIncompatibleQos(&n_->qos_, topic_ + " reader", true, st);
  }

 private:
  BodyNode* n_;
  std::string topic_;
  std::mutex m_;
  msg::Angles msg_;
  AnglesSample sample_;
};

std::unique_ptr<BodyNode> BodyNode::Create(const NodeOptions& opt, SiteConfig site, std::string* error) {
  std::unique_ptr<BodyNode> n(new BodyNode());
  n->opt_ = opt;
  n->part_ = LpsParticipant::Create(opt, opt.name, error);
  if (!n->part_) return nullptr;
  if (!CreateBodyTopics(n->part_.get(), opt, &n->topics_, error)) return nullptr;
  n->core_ = std::make_unique<BodyCore>(std::move(site), opt.max_hits, AnglesTopic(opt));
  n->writer_listener_ = std::make_unique<QosWriterListener>(&n->qos_, BodyPoseTopic(opt) + " writer");
  n->pose_writer_ = n->part_->CreateWriter(
      n->topics_.body_pose, opt.profiles.pose_writer, n->writer_listener_.get(),
      dds::StatusMask::offered_incompatible_qos() << dds::StatusMask::publication_matched(), error);
  if (!n->pose_writer_) return nullptr;
  if (opt.ros2.enabled) {
    n->ros2_ = Ros2BodyOutput::Create(n->part_.get(), opt, n->core_->site(), &n->qos_, error);
    if (!n->ros2_) return nullptr;
  }
  std::string bodies;
  for (const Body& b : n->core_->site().bodies)
    bodies += (bodies.empty() ? "" : ", ") + std::to_string(b.id) + " (" + b.name + ")";
  spdlog::info("body mode: {} transmitters, bodies {}; {} -> {} (no IMU input: the trackers run on the angles alone)",
               n->core_->site().transmitters.size(), bodies, AnglesTopic(opt), BodyPoseTopic(opt));
  return n;
}

BodyNode::~BodyNode() {
  StopInput();
  part_.reset();  // its entities (and with them every listener callback) before the listeners and the core
}

bool BodyNode::StartInput(std::string* error) {
  if (angles_reader_) return true;
  listener_ = std::make_unique<AnglesListener>(this, AnglesTopic(opt_));
  angles_reader_ = part_->CreateReader(topics_.angles, opt_.profiles.timing_reader, listener_.get(),
                                       dds::StatusMask::data_available() << dds::StatusMask::subscription_matched()
                                                                          << dds::StatusMask::requested_incompatible_qos(),
                                       error);
  return angles_reader_ != nullptr;
}

void BodyNode::StopInput() {
  if (!angles_reader_ || !part_) return;
  part_->Delete(angles_reader_);
  angles_reader_ = nullptr;
}

void BodyNode::OnSample(const AnglesSample& s) {
  const BodyPoseOut* p = core_->Process(s);
  if (!p) return;
  ToMsg(*p, HostNowNs(), &pose_msg_);
  if (!pose_writer_->write(&pose_msg_)) {
    pose_writes_failed_.fetch_add(1, std::memory_order_relaxed);
    if (write_fail_log_.Allow(SteadyNowNs()))
      spdlog::warn("{}: body {} revolution {}: the writer refused the pose", BodyPoseTopic(opt_), p->body_id,
                   p->revolution);
  }
  if (ros2_) ros2_->Publish(*p);
}

}  // namespace lps::node
