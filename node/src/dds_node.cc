#include <lps_node/dds_node.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>

namespace lps::node {

using eprosima::fastrtps::types::ReturnCode_t;

namespace {
int FindInstance(const std::vector<std::pair<dds::InstanceHandle_t, int>>& v, const dds::InstanceHandle_t& h) {
  for (const auto& [k, id] : v)
    if (k == h) return id;
  return -1;
}
}  // namespace

class DdsNode::ReaderListener : public dds::DataReaderListener {
 public:
  explicit ReaderListener(NodeCore* core) : core_(core) { sample_.hits.reserve(msg::MAX_HITS); }

  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&msg_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      FromMsg(msg_, &sample_);
      sample_.taken_ns = HostNowNs();
      {
        std::lock_guard<std::mutex> l(m_);
        if (FindInstance(instances_, info.instance_handle) < 0)
          instances_.emplace_back(info.instance_handle, sample_.transmitter_id);
      }
      core_->OnTiming(sample_);  // validates and queues; never solves here
    }
  }

  void on_requested_deadline_missed(dds::DataReader*, const dds::RequestedDeadlineMissedStatus& st) override {
    int id;
    {
      std::lock_guard<std::mutex> l(m_);
      id = FindInstance(instances_, st.last_instance_handle);
    }
    const uint64_t n = core_->health().OnRequestedDeadlineMissed(id, static_cast<uint64_t>(st.total_count_change));
    if (n <= 3 || n % 100 == 0)
      spdlog::warn("timing deadline missed: transmitter {} sent no revolution in time ({} misses for it, {} total)", id,
                   n, st.total_count);
  }

  void on_liveliness_changed(dds::DataReader*, const dds::LivelinessChangedStatus& st) override {
    core_->health().OnLivelinessChanged(st.alive_count, static_cast<uint64_t>(std::abs(st.alive_count_change) +
                                                                              std::abs(st.not_alive_count_change)));
    spdlog::info("timing writers alive: {} (not alive: {})", st.alive_count, st.not_alive_count);
  }

  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& st) override {
    spdlog::info("timing reader: {} writer(s) matched", st.current_count);
  }

  void on_requested_incompatible_qos(dds::DataReader*, const dds::RequestedIncompatibleQosStatus& st) override {
    spdlog::warn("timing reader: a writer has incompatible QoS (policy id {}); check its deadline <= ours",
                 st.last_policy_id);
  }

 private:
  NodeCore* core_;
  msg::Timing msg_;
  TimingSample sample_;
  std::mutex m_;
  std::vector<std::pair<dds::InstanceHandle_t, int>> instances_;
};

class DdsNode::WriterListener : public dds::DataWriterListener {
 public:
  explicit WriterListener(DdsNode* n) : node_(n) {}
  void on_offered_deadline_missed(dds::DataWriter*, const dds::OfferedDeadlineMissedStatus& st) override {
    const int id = node_->PoseInstance(st.last_instance_handle);
    if (!node_->core_) return;
    const uint64_t n = node_->core_->health().OnOfferedDeadlineMissed(id, static_cast<uint64_t>(st.total_count_change));
    if (n <= 3 || n % 100 == 0)
      spdlog::warn("pose deadline missed: no pose for transmitter {} in time ({} misses for it, {} total)", id, n,
                   st.total_count);
  }
  void on_liveliness_lost(dds::DataWriter*, const dds::LivelinessLostStatus& st) override {
    if (node_->core_) node_->core_->health().OnLivelinessLost(static_cast<uint64_t>(st.total_count_change));
    spdlog::warn("pose writer: liveliness lost ({} times)", st.total_count);
  }
  void on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& st) override {
    spdlog::info("pose writer: {} reader(s) matched", st.current_count);
  }
  void on_offered_incompatible_qos(dds::DataWriter*, const dds::OfferedIncompatibleQosStatus& st) override {
    spdlog::warn("pose writer: a reader requested incompatible QoS (policy id {})", st.last_policy_id);
  }

 private:
  DdsNode* node_;
};

std::unique_ptr<DdsNode> DdsNode::Create(const NodeOptions& opt, std::string* error) {
  std::unique_ptr<DdsNode> n(new DdsNode());
  n->opt_ = opt;
  n->lat_inside_.resize(kLatencyWindow);
  n->lat_before_.resize(kLatencyWindow);
  n->part_ = LpsParticipant::Create(opt, opt.name, error);
  if (!n->part_) return nullptr;
  n->writer_listener_ = std::make_unique<WriterListener>(n.get());
  n->pose_writer_ = n->part_->CreateWriter(n->part_->pose(), opt.profiles.pose_writer, n->writer_listener_.get(),
                                           dds::StatusMask::all(), error);
  if (!n->pose_writer_) return nullptr;
  n->health_writer_ =
      n->part_->CreateWriter(n->part_->health(), opt.profiles.health_writer, nullptr, dds::StatusMask::none(), error);
  if (!n->health_writer_) return nullptr;
  const auto& dl = n->pose_writer_->get_qos().deadline().period;
  spdlog::info("DDS domain {}: publishing {} and {}; pose deadline {} ms (profiles from {})", opt.domain_id,
               opt.PoseTopic(), opt.HealthTopic(), dl.seconds * 1e3 + dl.nanosec * 1e-6,
               opt.qos_file.empty() ? "(none)" : opt.qos_file);
  return n;
}

DdsNode::~DdsNode() {
  StopInput();
  part_.reset();
}

bool DdsNode::StartInput(NodeCore* core, std::string* error) {
  core_ = core;
  reader_listener_ = std::make_unique<ReaderListener>(core);
  timing_reader_ = part_->CreateReader(part_->timing(), opt_.profiles.timing_reader, reader_listener_.get(),
                                       dds::StatusMask::all(), error);
  if (!timing_reader_) return false;
  const auto& dl = timing_reader_->get_qos().deadline().period;
  if (dl == eprosima::fastrtps::c_TimeInfinite)
    spdlog::info("subscribed to {}; timing deadline checked by the node (node.timing_deadline_s), none in DDS",
                 opt_.TimingTopic());
  else
    spdlog::warn("subscribed to {}; the timing reader's profile sets a DDS deadline of {} ms: its misses add to "
                 "node.timing_deadline_s's, and Fast DDS restarts that timer on every sample, on the latency path "
                 "(bench/README.md); set node.timing_deadline_s: 0 to count only the DDS one",
                 opt_.TimingTopic(), dl.seconds * 1e3 + dl.nanosec * 1e-6);
  stop_health_ = false;
  health_thread_ = std::thread([this] { HealthLoop(); });
  return true;
}

void DdsNode::StopInput() {
  if (timing_reader_) {
    part_->Delete(timing_reader_);  // waits for a running listener callback
    timing_reader_ = nullptr;
  }
  {
    std::lock_guard<std::mutex> l(health_m_);
    stop_health_ = true;
    health_cv_.notify_all();
  }
  if (health_thread_.joinable()) health_thread_.join();
}

std::string DdsNode::LatencySummary() const {
  std::vector<int64_t> in, be;
  {
    std::lock_guard<std::mutex> l(lat_m_);
    in.assign(lat_inside_.begin(), lat_inside_.begin() + static_cast<long>(lat_filled_));
    for (size_t i = 0; i < lat_filled_; ++i)
      if (lat_before_[i] >= 0) be.push_back(lat_before_[i]);
  }
  if (in.empty()) return {};
  const auto pct = [](std::vector<int64_t>* v) {
    std::sort(v->begin(), v->end());
    const auto at = [v](double q) { return 1e-3 * static_cast<double>((*v)[static_cast<size_t>(q * (v->size() - 1))]); };
    return fmt::format("p50 {:.1f} p90 {:.1f} p99 {:.1f} max {:.1f} us", at(0.5), at(0.9), at(0.99), at(1.0));
  };
  std::string s = fmt::format("latency of the last {} solved poses: inside the node (timing taken -> pose written) {}",
                              in.size(), pct(&in));
  if (!be.empty()) s += "; source stamp -> taken (same-host clocks only) " + pct(&be);
  return s;
}

int DdsNode::PoseInstance(const dds::InstanceHandle_t& h) {
  std::lock_guard<std::mutex> l(inst_m_);
  return FindInstance(pose_instances_, h);
}

void DdsNode::Publish(const PoseOut& p) {
  msg::Pose m;
  const int64_t stamp = HostNowNs();
  if (p.taken_ns > 0 && p.solve_ns > 0) {
    std::lock_guard<std::mutex> l(lat_m_);
    lat_inside_[lat_next_] = stamp - p.taken_ns;
    lat_before_[lat_next_] = p.source_stamp_ns > 0 ? p.taken_ns - p.source_stamp_ns : -1;
    lat_next_ = (lat_next_ + 1) % kLatencyWindow;
    lat_filled_ = std::min(lat_filled_ + 1, kLatencyWindow);
  }
  ToMsg(p, stamp, &m);
  {
    std::lock_guard<std::mutex> l(inst_m_);
    bool known = false;
    for (const auto& [h, id] : pose_instances_) known |= (id == p.transmitter_id);
    if (!known) pose_instances_.emplace_back(pose_writer_->register_instance(&m), p.transmitter_id);
  }
  if (!pose_writer_->write(&m))
    spdlog::warn("transmitter {} sweep {}: pose write failed", p.transmitter_id, p.sweep);
}

void DdsNode::PublishHealth() {
  if (!core_) return;
  const HealthSnapshot s = core_->health().Snapshot();
  msg::Health m;
  ToMsg(s, HostNowNs(), &m);
  health_writer_->write(&m);
  for (const auto& t : s.transmitters)
    spdlog::debug("health tx {}: in {} ok {} rejected {} dropped {} deadline missed {}/{} solve p50 {} us p99 {} us",
                  t.transmitter_id, t.samples_in, t.poses(SolveStatus::OK), t.rejected, t.dropped_stale,
                  t.requested_deadline_missed, t.offered_deadline_missed, t.solve_ns_p50 / 1000, t.solve_ns_p99 / 1000);
}

void DdsNode::HealthLoop() {
  std::unique_lock<std::mutex> l(health_m_);
  while (!stop_health_) {
    const auto period = std::chrono::duration<double>(core_->options().health_period_s);
    if (health_cv_.wait_for(l, period, [this] { return stop_health_; })) break;
    l.unlock();
    PublishHealth();
    l.lock();
  }
}

}  // namespace lps::node
