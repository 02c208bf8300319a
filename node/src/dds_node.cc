#include <lps_node/dds_node.h>
#include <lps_node/dds_qos.h>
#include <lps_node/ros2_output.h>
#include <lps_node/ros2_imu_input.h>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <map>

namespace lps::node {

using eprosima::fastrtps::types::ReturnCode_t;

namespace {
int FindInstance(const std::vector<std::pair<dds::InstanceHandle_t, int>>& v, const dds::InstanceHandle_t& h) {
  for (const auto& [k, id] : v)
    if (k == h) return id;
  return -1;
}

std::string HandleString(const dds::InstanceHandle_t& h) {
  std::string s;
  for (size_t i = 0; i < 16; ++i) s += fmt::format("{:02x}", h.value[i]);
  return s;
}
}  // namespace

// Lock rule: no mutex of this file is held while calling into
// DDS. Fast DDS calls the listeners with its own entity locks held (the
// event thread holds the writer's while it runs on_offered_deadline_missed),
// so a DDS call made under a lock that a listener also takes is a
// lock-order inversion: it deadlocked the node under a storm of ids.
class DdsNode::ReaderListener : public dds::DataReaderListener {
 public:
  ReaderListener(NodeCore* core, QosWatch* qos, std::string topic) : core_(core), qos_(qos), topic_(std::move(topic)) {
    sample_.hits.reserve(msg::MAX_HITS);
  }

  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&msg_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      qos_->Delivered(ToHandle(info.publication_handle), SteadyNowNs());
      FromMsg(msg_, &sample_);
      sample_.taken_ns = HostNowNs();
      if (!AcceptSource(sample_.transmitter_id, info.publication_handle, info.instance_handle)) continue;
      core_->OnTiming(sample_);  // validates and queues; never solves here
    }
  }

  void on_requested_deadline_missed(dds::DataReader*, const dds::RequestedDeadlineMissedStatus& st) override {
    int id = -1;
    {
      std::lock_guard<std::mutex> l(m_);
      for (const auto& [tx, src] : sources_)
        if (src.instance == st.last_instance_handle) id = tx;
    }
    const uint64_t n = core_->health().OnRequestedDeadlineMissed(id, static_cast<uint64_t>(st.total_count_change));
    if (n <= 3 || n % 100 == 0)
      spdlog::warn("timing deadline missed: transmitter {} sent no revolution in time ({} misses for it, {} total)", id,
                   n, st.total_count);
  }

  void on_liveliness_changed(dds::DataReader*, const dds::LivelinessChangedStatus& st) override {
    core_->health().OnLivelinessChanged(st.alive_count, static_cast<uint64_t>(std::abs(st.alive_count_change) +
                                                                              std::abs(st.not_alive_count_change)));
    if (st.not_alive_count_change > 0) Gone(st.last_publication_handle);
    spdlog::info("timing writers alive: {} (not alive: {})", st.alive_count, st.not_alive_count);
  }

  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& st) override {
    if (st.current_count_change < 0) Gone(st.last_publication_handle);
    if (st.current_count_change > 0) qos_->WriterMatched(ToHandle(st.last_publication_handle), SteadyNowNs());
    if (st.current_count_change < 0) qos_->WriterUnmatched(ToHandle(st.last_publication_handle));
    spdlog::info("timing reader: {} writer(s) matched", st.current_count);
  }

  void on_requested_incompatible_qos(dds::DataReader*, const dds::RequestedIncompatibleQosStatus& st) override {
    ReportIncompatibleQos(qos_, topic_ + " reader", true, st);
  }

  // Samples DDS dropped before they reached us: counted in health, logged.
  void on_sample_lost(dds::DataReader*, const dds::SampleLostStatus& st) override {
    const uint64_t n = core_->health().OnDdsSampleLost(static_cast<uint64_t>(st.total_count_change));
    if (lost_log_.Allow(SteadyNowNs()))
      spdlog::warn("timing reader: {} sample(s) lost inside DDS ({} so far)", st.total_count_change, n);
  }
  void on_sample_rejected(dds::DataReader*, const dds::SampleRejectedStatus& st) override {
    const uint64_t n = core_->health().OnDdsSampleRejected(static_cast<uint64_t>(st.total_count_change));
    if (rejected_log_.Allow(SteadyNowNs()))
      spdlog::warn("timing reader: {} sample(s) rejected by DDS resource limits (reason {}; {} so far): more "
                   "transmitter keys or samples than config/lps_qos.xml allows",
                   st.total_count_change, static_cast<int>(st.last_reason), n);
  }

 private:
  // Duplicate sources: the first writer (publication handle) to
  // deliver a configured transmitter id is its source; samples of that id
  // from any other writer are counted and dropped while the source is alive.
  // It stops being the source when DDS reports it gone (unmatched or not
  // alive) or after kSourceTimeoutNs without a sample from it; the next
  // writer to deliver the id takes over (a restarted hub).
  static constexpr int64_t kSourceTimeoutNs = 500'000'000;
  struct Source {
    dds::InstanceHandle_t writer;    // current source's publication handle
    dds::InstanceHandle_t instance;  // the id's instance handle (deadline statuses)
    int64_t last_ns = 0;             // steady clock, its last sample
    bool have = false;
    std::vector<dds::InstanceHandle_t> foreign;  // other writers seen while it was current (a few)
  };

  bool AcceptSource(int id, const dds::InstanceHandle_t& writer, const dds::InstanceHandle_t& instance) {
    if (!core_->KnowsTransmitter(id)) return true;  // OnTiming counts it; no state kept for unknown ids
    const int64_t now = SteadyNowNs();
    bool duplicate = false, new_foreign = false, takeover = false;
    dds::InstanceHandle_t previous;
    {
      std::lock_guard<std::mutex> l(m_);
      Source& s = sources_[id];  // configured ids only: bounded by kMaxTransmitters
      s.instance = instance;
      if (!s.have || s.writer == writer || now - s.last_ns > kSourceTimeoutNs) {
        takeover = s.have && s.writer != writer;
        previous = s.writer;
        if (takeover) s.foreign.clear();
        s.writer = writer;
        s.have = true;
        s.last_ns = now;
      } else {
        duplicate = true;
        if (std::find(s.foreign.begin(), s.foreign.end(), writer) == s.foreign.end()) {
          new_foreign = true;
          if (s.foreign.size() < 16) s.foreign.push_back(writer);
        }
      }
    }
    if (takeover)
      spdlog::warn("transmitter {}: source changed to writer {} (writer {} silent for more than {} ms or gone)", id,
                   HandleString(writer), HandleString(previous), kSourceTimeoutNs / 1000000);
    if (!duplicate) return true;
    const uint64_t n = core_->health().OnDuplicateSource(id, new_foreign);
    if (new_foreign || dup_log_.Allow(now))
      spdlog::error("transmitter {}: a second source: writer {} publishes this id while writer {} is its source; its "
                    "samples are ignored ({} ignored so far)",
                    id, HandleString(writer), HandleString(CurrentSource(id)), n);
    return false;
  }

  dds::InstanceHandle_t CurrentSource(int id) {
    std::lock_guard<std::mutex> l(m_);
    auto it = sources_.find(id);
    return it == sources_.end() ? dds::InstanceHandle_t() : it->second.writer;
  }

  void Gone(const dds::InstanceHandle_t& writer) {
    std::lock_guard<std::mutex> l(m_);
    for (auto& [id, s] : sources_) {
      if (s.have && s.writer == writer) s.have = false;
      s.foreign.erase(std::remove(s.foreign.begin(), s.foreign.end(), writer), s.foreign.end());
    }
  }

  NodeCore* core_;
  QosWatch* qos_;
  std::string topic_;
  msg::Timing msg_;
  TimingSample sample_;
  std::mutex m_;  // guards sources_; never held across a DDS call
  std::map<int, Source> sources_;
  LogRateLimit lost_log_, rejected_log_, dup_log_;
};

// The gyro reader: converts and hands each Rate sample to NodeCore::OnRate
// (checks, buffers; the revolution it falls in uses it). No allocation after
// the first samples (the message's and the batch's sequences are reserved).
class DdsNode::RateListener : public dds::DataReaderListener {
 public:
  RateListener(NodeCore* core, QosWatch* qos, std::string topic) : core_(core), qos_(qos), topic_(std::move(topic)) {
    msg_.samples().reserve(msg::MAX_RATE_SAMPLES);
    batch_.samples.reserve(msg::MAX_RATE_SAMPLES);
  }
  void on_data_available(dds::DataReader* r) override {
    dds::SampleInfo info;
    while (r->take_next_sample(&msg_, &info) == ReturnCode_t::RETCODE_OK) {
      if (!info.valid_data) continue;
      FromMsg(msg_, &batch_);
      core_->OnRate(batch_);
    }
  }
  void on_subscription_matched(dds::DataReader*, const dds::SubscriptionMatchedStatus& st) override {
    spdlog::info("gyro reader: {} writer(s) matched", st.current_count);
  }
  void on_requested_incompatible_qos(dds::DataReader*, const dds::RequestedIncompatibleQosStatus& st) override {
    ReportIncompatibleQos(qos_, topic_ + " reader", true, st);
  }

 private:
  NodeCore* core_;
  QosWatch* qos_;
  std::string topic_;
  msg::Rate msg_;
  RateBatch batch_;
};

// The timing reader reads a content-filtered topic whose filter (this class)
// passes only configured transmitter ids. It runs inside Fast DDS before a
// sample enters the reader's history, so an unconfigured id never creates a
// reader instance: a storm of ids can no longer fill the reader's 256
// instances and lock out a configured transmitter that starts later (Fast
// DDS frees an instance only once it is not alive). The samples it drops are
// counted as unknown transmitters (NodeCore::OnUnknownTransmitter).
//
// The gyro reader has its own (kRateClass): Rate's first member is also the
// key transmitter_id. A Rate sample of an unconfigured id is dropped there
// undecoded and counted as one rejected gyro sample (NodeCore::OnRate with
// no samples cannot say how many it carried).
class DdsNode::IdFilter : public dds::IContentFilter, public dds::IContentFilterFactory {
 public:
  static constexpr const char* kClass = "LPS_CONFIGURED_TRANSMITTERS";
  static constexpr const char* kRateClass = "LPS_CONFIGURED_GYROS";
  IdFilter(NodeCore* core, bool rate, QosWatch* qos, ShardOptions shard, std::atomic<uint64_t>* outside)
      : core_(core), rate_(rate), qos_(qos), shard_(std::move(shard)), outside_(outside) {}

  bool evaluate(const SerializedPayload& p, const FilterSampleInfo&, const GUID_t& writer) const override {
    // CDR: a 4-byte encapsulation header (byte 1 bit 0: little endian), then
    // Timing's first member, the key transmitter_id (int32). Anything shorter
    // goes on to the normal path (and its deserialisation).
    if (!p.data || p.length < 8) return true;
    // Fast CDR 1.0 decodes only plain XCDR1 (CDR_BE 0x0000, CDR_LE 0x0001):
    // an XCDR2 payload (0x0006-0x000b, 0x0010-0x0015) from a writer that
    // matched anyway would decode into wrong numbers. Dropped and counted.
    if (!IsPlainCdr(p.data, p.length)) {
      const uint64_t n = qos_->OnRejectedEncoding();
      if (encoding_log_.Allow(SteadyNowNs())) {
        std::string w;
        for (auto b : writer.guidPrefix.value) w += fmt::format("{:02x}", b);
        spdlog::error("{} reader: a sample in encoding 0x{:02x}{:02x} from writer {}, not XCDR1 (CDR): Fast DDS "
                      "2.9 reads only XCDR1; dropped ({} so far, health rejected_encoding)",
                      rate_ ? "gyro" : "timing", p.data[0], p.data[1], w, n);
      }
      return false;
    }
    uint32_t u;
    std::memcpy(&u, p.data + 4, 4);
    if (!(p.data[1] & 1)) u = __builtin_bswap32(u);
    const int id = static_cast<int>(u);
    // node.shard: another node's transmitter, expected here: dropped and
    // counted, no log line (DdsNode::OutsideShard). An id configured
    // nowhere is unknown here as on any node (counted and logged below).
    // Which ids the other shards serve is the configuration's at start.
    if (!shard_.Contains(id) && shard_.ServedElsewhere(id)) {
      outside_->fetch_add(1, std::memory_order_relaxed);
      return false;
    }
    if (core_->KnowsTransmitter(id)) return true;
    if (rate_)
      core_->health().OnRates(id, 1, 1);
    else
      core_->OnUnknownTransmitter(id, -1);
    return false;
  }
  ReturnCode_t create_content_filter(const char*, const char*, const eprosima::fastdds::dds::TopicDataType*,
                                     const char*, const ParameterSeq&, IContentFilter*& instance) override {
    instance = this;
    return ReturnCode_t::RETCODE_OK;
  }
  ReturnCode_t delete_content_filter(const char*, IContentFilter*) override { return ReturnCode_t::RETCODE_OK; }

 private:
  NodeCore* core_;
  bool rate_;
  QosWatch* qos_;
  const ShardOptions shard_;
  std::atomic<uint64_t>* outside_;
  mutable LogRateLimit encoding_log_;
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
    ReportIncompatibleQos(&node_->qos_, node_->opt_.PoseTopic() + " writer", false, st);
  }

 private:
  DdsNode* node_;
};

std::unique_ptr<DdsNode> DdsNode::Create(const NodeOptions& opt, std::string* error) {
  std::unique_ptr<DdsNode> n(new DdsNode());
  n->opt_ = opt;
  n->lat_inside_.resize(kLatencyWindow);
  n->lat_before_.resize(kLatencyWindow);
  // Fast DDS 2.9 checks DATA_REPRESENTATION only on the writer's side of a
  // match: its reader matches an XCDR2-only writer (whose DDS refuses the
  // reader, so no sample ever comes). The node checks the offer itself.
  DdsNode* self = n.get();
  n->part_ = LpsParticipant::Create(opt, opt.name, error,
                                    [self](const eprosima::fastrtps::rtps::WriterDiscoveryInfo& w) {
                                      self->OnWriterDiscovered(w);
                                    },
                                    opt.standby.enabled ? opt.standby.liveliness_lease_s : 0);
  if (!n->part_) return nullptr;
  n->writer_listener_ = std::make_unique<WriterListener>(n.get());
  // node.standby: the exclusive profile (OWNERSHIP EXCLUSIVE, a short
  // liveliness lease), with the configured strength and, when set, lease.
  const auto standby = [&opt](dds::DataWriterQos* q) {
    if (!opt.standby.enabled) return;
    q->ownership().kind = dds::EXCLUSIVE_OWNERSHIP_QOS;
    q->ownership_strength().value = static_cast<uint32_t>(opt.standby.ownership_strength);
    {
      const double lease = opt.standby.liveliness_lease_s;
      q->liveliness().kind = dds::AUTOMATIC_LIVELINESS_QOS;
      q->liveliness().lease_duration = eprosima::fastrtps::Duration_t(lease);
      q->liveliness().announcement_period = eprosima::fastrtps::Duration_t(lease / 5);
    }
  };
  n->pose_writer_ = n->part_->CreateWriter(n->part_->pose(), opt.PoseWriterProfile(), n->writer_listener_.get(),
                                           dds::StatusMask::all(), error, standby);
  if (!n->pose_writer_) return nullptr;
  if (opt.standby.enabled) {
    const auto& q = n->pose_writer_->get_qos();
    const auto& lv = q.liveliness();
    if (lv.lease_duration == eprosima::fastrtps::c_TimeInfinite) {
      *error = "node.standby: the pose writer's profile '" + opt.PoseWriterProfile() +
               "' has an infinite liveliness lease: a dead primary would never be noticed; set one in the profile "
               "or node.standby.liveliness_lease_s";
      return nullptr;
    }
    spdlog::info("hot standby: pose writer OWNERSHIP EXCLUSIVE, strength {}, liveliness {} lease {} ms "
                 "(announced every {} ms), participant lease the same; poses reach EXCLUSIVE readers (profile {}) "
                 "from the strongest alive node",
                 q.ownership_strength().value, lv.kind == dds::AUTOMATIC_LIVELINESS_QOS ? "AUTOMATIC" : "MANUAL",
                 lv.lease_duration.seconds * 1e3 + lv.lease_duration.nanosec * 1e-6,
                 lv.announcement_period.seconds * 1e3 + lv.announcement_period.nanosec * 1e-6,
                 opt.PoseReaderProfile());
  }
  n->health_listener_ = std::make_unique<QosWriterListener>(&n->qos_, opt.HealthTopic() + " writer");
  n->health_writer_ = n->part_->CreateWriter(n->part_->health(), opt.profiles.health_writer, n->health_listener_.get(),
                                             dds::StatusMask::offered_incompatible_qos(), error);
  if (!n->health_writer_) return nullptr;
  if (opt.ros2.enabled) {
    n->ros2_ = Ros2Output::Create(n->part_.get(), opt, &n->qos_, error);
    if (!n->ros2_) return nullptr;
  }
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
  reader_listener_ = std::make_unique<ReaderListener>(core, &qos_, opt_.TimingTopic());
  id_filter_ = std::make_unique<IdFilter>(core, false, &qos_, opt_.shard, &outside_shard_);
  auto* dp = part_->participant();
  if (dp->register_content_filter_factory(IdFilter::kClass, id_filter_.get()) != ReturnCode_t::RETCODE_OK) {
    *error = "cannot register the transmitter id filter";
    return false;
  }
  timing_filtered_ = dp->create_contentfilteredtopic(opt_.TimingTopic() + "_configured", part_->timing(),
                                                     "transmitter_id configured", {}, IdFilter::kClass);
  if (!timing_filtered_) {
    *error = "cannot create the content-filtered timing topic";
    return false;
  }
  timing_reader_ = part_->CreateReader(timing_filtered_, opt_.profiles.timing_reader, reader_listener_.get(),
                                       dds::StatusMask::all(), error);
  if (!timing_reader_) return false;
  if (opt_.rate_input) {
    rate_listener_ = std::make_unique<RateListener>(core, &qos_, opt_.RateTopic());
    rate_filter_ = std::make_unique<IdFilter>(core, true, &qos_, opt_.shard, &outside_shard_rate_);
    if (dp->register_content_filter_factory(IdFilter::kRateClass, rate_filter_.get()) != ReturnCode_t::RETCODE_OK) {
      *error = "cannot register the gyro id filter";
      return false;
    }
    rate_filtered_ = dp->create_contentfilteredtopic(opt_.RateTopic() + "_configured", part_->rate(),
                                                     "transmitter_id configured", {}, IdFilter::kRateClass);
    if (!rate_filtered_) {
      *error = "cannot create the content-filtered gyro topic";
      return false;
    }
    rate_reader_ = part_->CreateRateReader(rate_filtered_, opt_.profiles.rate_reader, rate_listener_.get(), error);
    if (!rate_reader_) return false;
    spdlog::info("subscribed to {} (gyro samples: the tracker's angular-rate input; node.rate_input)",
                 opt_.RateTopic());
  }
  if (ros2_ && opt_.ros2.imu_input) {
    ros2_imu_ = Ros2ImuInput::Create(part_.get(), opt_, ros2_.get(), core, &qos_, error);
    if (!ros2_imu_) return false;
  }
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
  ros2_imu_.reset();  // its readers first: their callbacks use core_
  if (rate_reader_) {
    part_->Delete(rate_reader_);
    rate_reader_ = nullptr;
  }
  if (rate_filtered_) {
    part_->participant()->delete_contentfilteredtopic(rate_filtered_);
    part_->participant()->unregister_content_filter_factory(IdFilter::kRateClass);
    rate_filtered_ = nullptr;
  }
  if (timing_reader_) {
    part_->Delete(timing_reader_);  // waits for a running listener callback
    timing_reader_ = nullptr;
  }
  if (timing_filtered_) {
    part_->participant()->delete_contentfilteredtopic(timing_filtered_);
    part_->participant()->unregister_content_filter_factory(IdFilter::kClass);
    timing_filtered_ = nullptr;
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

dds::InstanceHandle_t DdsNode::PoseHandle(int id, msg::Pose* m) {
  {
    std::lock_guard<std::mutex> l(inst_m_);
    for (const auto& [h, i] : pose_instances_)
      if (i == id) return h;
    if (pose_instances_.size() >= static_cast<size_t>(kMaxTransmitters)) return dds::HANDLE_NIL;
  }
  // Outside inst_m_ (the lock rule above): the writer's event thread holds
  // the writer's lock while it waits for inst_m_ in PoseInstance.
  const dds::InstanceHandle_t h = pose_writer_->register_instance(m);
  if (h == dds::HANDLE_NIL) return h;
  std::lock_guard<std::mutex> l(inst_m_);
  for (const auto& [k, i] : pose_instances_)
    if (i == id) return k;  // registered meanwhile by another worker: the same key gives the same handle
  if (pose_instances_.size() < static_cast<size_t>(kMaxTransmitters)) pose_instances_.emplace_back(h, id);
  return h;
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
  ReturnCode_t rc;
  {
    std::lock_guard<std::mutex> w(pose_write_m_);  // see dds_node.h: the type support's key buffer is shared
    const dds::InstanceHandle_t h = PoseHandle(p.transmitter_id, &m);
    rc = pose_writer_->write(&m, h);
  }
  if (rc != ReturnCode_t::RETCODE_OK) pose_writes_failed_.fetch_add(1, std::memory_order_relaxed);
  if (rc != ReturnCode_t::RETCODE_OK && write_fail_log_.Allow(SteadyNowNs()))
    spdlog::warn("transmitter {} sweep {}: pose write failed (return code {})", p.transmitter_id, p.sweep, rc());
  if (ros2_) ros2_->Publish(p);
}

void DdsNode::PublishHealth() {
  if (!core_) return;
  const HealthSnapshot s = core_->health().Snapshot();
  CheckSilentWriters();
  const auto qos = qos_.Snapshot();
  const int64_t stamp = HostNowNs();
  const uint64_t writes_failed = pose_writes_failed_.load(std::memory_order_relaxed);
  msg::Health m;
  for (size_t page = 0, pages = HealthPages(s); page < pages; ++page) {
    ToMsg(s, stamp, page, &m);
    ToMsg(qos, &m);
    m.pose_writes_failed(writes_failed);
    health_writer_->write(&m);
  }
  for (const auto& t : s.transmitters)
    spdlog::debug("health tx {}: in {} ok {} rejected {} dropped {} deadline missed {}/{} solve p50 {} us p99 {} us",
                  t.transmitter_id, t.samples_in, t.poses(SolveStatus::OK), t.rejected, t.dropped_stale,
                  t.requested_deadline_missed, t.offered_deadline_missed, t.solve_ns_p50 / 1000, t.solve_ns_p99 / 1000);
}

void DdsNode::OnWriterDiscovered(const eprosima::fastrtps::rtps::WriterDiscoveryInfo& w) {
  using W = eprosima::fastrtps::rtps::WriterDiscoveryInfo;
  const std::string topic = w.info.topicName().to_string();
  if (w.status == W::REMOVED_WRITER || (topic != opt_.TimingTopic() && (topic != opt_.RateTopic() || !opt_.rate_input)))
    return;
  const auto& reps = w.info.m_qos.representation.m_value;
  if (reps.empty() || std::find(reps.begin(), reps.end(), dds::XCDR_DATA_REPRESENTATION) != reps.end()) return;
  std::string offered;
  for (auto r : reps)
    offered += std::string(offered.empty() ? "" : ", ") +
               (r == dds::XCDR2_DATA_REPRESENTATION ? "XCDR2" : r == dds::XML_DATA_REPRESENTATION ? "XML" : "?");
  std::string guid;
  for (auto b : w.info.guid().guidPrefix.value) guid += fmt::format("{:02x}", b);
  for (auto b : w.info.guid().entityId.value) guid += fmt::format("{:02x}", b);
  spdlog::error("{}", qos_.OnIncompatiblePolicy(topic + " reader", true, dds::DATAREPRESENTATION_QOS_POLICY_ID,
                                                "writer " + guid + " offers " + offered + " only"));
}

// A matched timing writer that delivered nothing the node took for
// kSilentDeadlines timing deadlines (node.timing_deadline_s; off when 0):
// matched at the DDS level, yet no data flows (an encoding the node cannot
// read, only unconfigured transmitter ids, or a writer that never writes).
void DdsNode::CheckSilentWriters() {
  const double dl = core_->options().timing_deadline_s;
  const int64_t limit = static_cast<int64_t>(kSilentDeadlines * dl * 1e9);
  std::vector<QosWatch::Handle> newly;
  const int silent = qos_.CheckSilent(SteadyNowNs(), limit, &newly);
  for (const auto& h : newly)
    spdlog::warn("{}: matched writer {} has delivered no sample the node could use for {} ms ({} timing deadlines): "
                 "check its transmitter ids, its data representation (XCDR1) and that it writes ({} silent now)",
                 opt_.TimingTopic(), HandleHex(h), limit / 1000000, kSilentDeadlines, silent);
}

void DdsNode::HealthLoop() {
  std::unique_lock<std::mutex> l(health_m_);
  while (!stop_health_) {
    const auto period = std::chrono::duration<double>(core_->health_period_s());
    if (health_cv_.wait_for(l, period, [this] { return stop_health_; })) break;
    l.unlock();
    PublishHealth();
    l.lock();
  }
}

std::string DdsNode::LimitsError(size_t n) const {
  struct E {
    const char* what;
    const std::string& profile;
    int32_t max_instances;
  };
  std::vector<E> es;
  es.push_back({"pose writer", opt_.PoseWriterProfile(), pose_writer_->get_qos().resource_limits().max_instances});
  if (timing_reader_)
    es.push_back({"timing reader", opt_.profiles.timing_reader,
                  timing_reader_->get_qos().resource_limits().max_instances});
  if (rate_reader_)
    es.push_back({"gyro reader", opt_.profiles.rate_reader, rate_reader_->get_qos().resource_limits().max_instances});
  for (const auto& e : es)
    if (e.max_instances > 0 && static_cast<size_t>(e.max_instances) < n)
      return fmt::format("{} transmitters configured, but the {}'s QoS profile '{}' ({}) allows {} instances "
                         "(resource_limits max_instances): raise it to at least {}",
                         n, e.what, e.profile, opt_.qos_file.empty() ? "Fast DDS defaults" : opt_.qos_file,
                         e.max_instances, n);
  return {};
}

}  // namespace lps::node
