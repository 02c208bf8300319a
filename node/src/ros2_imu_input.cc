#include <lps_node/dds_qos.h>
#include <lps_node/node_core.h>
#include <lps_node/ros2_imu_input.h>
#include <lps_node/ros2_output.h>

#include <ros2_msgs.h>
#include <ros2_msgsPubSubTypes.h>

#include <spdlog/spdlog.h>

#include <fmt/format.h>

namespace lps::node {

namespace sm = sensor_msgs::msg::dds_;
using eprosima::fastrtps::types::ReturnCode_t;

const char* ToString(ImuVerdict v) {
  switch (v) {
    case ImuVerdict::OK: return "OK";
    case ImuVerdict::NO_HUB_CLOCK: return "NO_HUB_CLOCK";
    case ImuVerdict::WRONG_FRAME: return "WRONG_FRAME";
    case ImuVerdict::BAD_STAMP: return "BAD_STAMP";
  }
  return "?";
}

ImuVerdict FromRos2Imu(const sm::Imu_& m, const std::string& frame_id, bool have_clock, int64_t host_minus_hub_ns,
                       TimedRate* out, std::string* why) {
  if (m.header().frame_id() != frame_id) {
    *why = "header.frame_id '" + m.header().frame_id() + "' is not the transmitter's frame '" + frame_id +
           "': angular_velocity must be in the transmitter's body frame (the node has no TF tree)";
    return ImuVerdict::WRONG_FRAME;
  }
  const auto& st = m.header().stamp();
  if (st.nanosec() >= 1'000'000'000u) {
    *why = fmt::format("header.stamp.nanosec = {} is not below 1e9", st.nanosec());
    return ImuVerdict::BAD_STAMP;
  }
  if (!have_clock) {
    *why = "no hub clock yet (before the transmitter's first OK pose)";
    return ImuVerdict::NO_HUB_CLOCK;
  }
  // int64 throughout: sec is int32, so the product cannot overflow; the
  // range of the result is NodeCore::OnRate's check (kMaxHubTimeNs).
  const int64_t host = int64_t{st.sec()} * 1'000'000'000 + int64_t{st.nanosec()};
  out->t_ns = host - host_minus_hub_ns;
  out->w = Vec3(m.angular_velocity().x(), m.angular_velocity().y(), m.angular_velocity().z());
  return ImuVerdict::OK;
}

// One transmitter's IMU reader. No allocation after the first sample (the
// batch holds one sample; the message's frame_id string keeps its capacity).
class Ros2ImuInput::Listener : public dds::DataReaderListener {
 public:
  Listener(int id, std::string frame, std::string topic, const Ros2Output* clocks, NodeCore* core, QosWatch* qos)
      : id_(id), frame_(std::move(frame)), topic_(std::move(topic)), clocks_(clocks), core_(core), qos_(qos) {
    batch_.transmitter_id = id;
    batch_.samples.resize(1);
  }
  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&msg_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      int64_t offset = 0;
      const bool have = clocks_->HostMinusHub(id_, &offset);
      why_.clear();
      const ImuVerdict v = FromRos2Imu(msg_, frame_, have, offset, &batch_.samples[0], &why_);
      if (v == ImuVerdict::OK) {
        core_->OnRate(batch_);  // its checks, its counters
      } else if (v == ImuVerdict::NO_HUB_CLOCK) {
        core_->health().OnRates(id_, 1, 0);
        core_->health().OnRatesConsumed(id_, 0, 0, 1);
      } else {
        const uint64_t k = core_->health().OnRates(id_, 1, 1);
        if (log_.Allow(SteadyNowNs()))
          spdlog::warn("{}: IMU sample rejected ({}, {} invalid or rejected gyro samples of transmitter {} so far): {}",
                       topic_, ToString(v), k, id_, why_);
      }
    }
  }
  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& st) override {
    spdlog::info("{} reader: {} IMU writer(s) matched", topic_, st.current_count);
  }
  void on_requested_incompatible_qos(dds::DataReader*, const dds::RequestedIncompatibleQosStatus& st) override {
    ReportIncompatibleQos(qos_, topic_ + " reader", true, st);
  }

 private:
  const int id_;
  const std::string frame_, topic_;
  const Ros2Output* clocks_;
  NodeCore* core_;
  QosWatch* qos_;
  sm::Imu_ msg_;
  RateBatch batch_;
  std::string why_;
  LogRateLimit log_;
};

std::unique_ptr<Ros2ImuInput> Ros2ImuInput::Create(LpsParticipant* part, const NodeOptions& opt,
                                                   const Ros2Output* clocks, NodeCore* core, QosWatch* qos,
                                                   std::string* error) {
  std::unique_ptr<Ros2ImuInput> in(new Ros2ImuInput());
  in->part_ = part;
  auto* dp = part->participant();
  dds::TypeSupport ts(new sm::Imu_PubSubType());
  if (ts.register_type(dp) != ReturnCode_t::RETCODE_OK) {
    *error = "cannot register type " + ts.get_type_name();
    return nullptr;
  }
  dds::DataReaderQos fallback = dds::DATAREADER_QOS_DEFAULT;
  fallback.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
  fallback.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  fallback.history().depth = 64;
  for (int id : opt.ros2.transmitter_ids) {
    if (in->reader(id)) continue;  // listed twice
    const std::string ros = opt.ros2.RosImuTopic(id), name = Ros2Options::DdsTopic(ros);
    dds::Topic* t = dp->create_topic(name, ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    if (!t) {
      *error = "cannot create topic " + name;
      return nullptr;
    }
    in->topics_.push_back(t);
    in->listeners_.push_back(std::make_unique<Listener>(id, opt.ros2.ChildFrame(id), name, clocks, core, qos));
    dds::DataReader* r = part->CreateReaderOr(t, opt.profiles.ros2_imu_reader, fallback,
                                              "the ROS 2 IMU readers use BEST_EFFORT, KEEP_LAST 64",
                                              in->listeners_.back().get(), error);
    if (!r) return nullptr;
    in->readers_.emplace_back(id, r);
    spdlog::info("ROS 2: transmitter {}'s gyro input from {} (sensor_msgs/Imu, frame {})", id, ros,
                 opt.ros2.ChildFrame(id));
  }
  return in;
}

Ros2ImuInput::~Ros2ImuInput() {
  for (auto& [id, r] : readers_) part_->Delete(r);
  for (dds::Topic* t : topics_) part_->participant()->delete_topic(t);
}

dds::DataReader* Ros2ImuInput::reader(int id) const {
  for (const auto& [i, r] : readers_)
    if (i == id) return r;
  return nullptr;
}

}  // namespace lps::node
