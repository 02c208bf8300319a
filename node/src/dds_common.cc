#include <lps_node/dds_common.h>

#include <fastdds/dds/log/Log.hpp>
#include <fastdds/dds/publisher/qos/DataWriterQos.hpp>
#include <fastdds/dds/subscriber/qos/DataReaderQos.hpp>
#include <fastrtps/config.h>
#include <fastrtps/xmlparser/XMLProfileManager.h>

#include <spdlog/spdlog.h>

#include <chrono>
#include <deque>
#include <mutex>
#include <set>

namespace lps::node {

static_assert(kMaxTransmitters == static_cast<int>(msg::MAX_TRANSMITTERS),
              "the node's transmitter limit is the Health sample's bound (idl/lps.idl)");
static_assert(kMaxHitsLimit <= static_cast<int>(msg::MAX_HITS),
              "the wire bound must let every sample the validator judges reach it");

using eprosima::fastrtps::types::ReturnCode_t;

bool LoadQosProfiles(const std::string& file, std::string* error) {
  static std::mutex m;
  static std::set<std::string> loaded;
  if (file.empty()) return true;
  std::lock_guard<std::mutex> l(m);
  if (loaded.count(file)) return true;
  if (dds::DomainParticipantFactory::get_instance()->load_XML_profiles_file(file) != ReturnCode_t::RETCODE_OK) {
    *error = "cannot load Fast DDS XML profiles from " + file;
    return false;
  }
  loaded.insert(file);
  return true;
}

namespace {

// Keeps Fast DDS's last SECURITY-category errors (its log thread calls
// Consume), so that a participant refused by the security plugins gets an
// error that says why, beside Fast DDS's own stdout line. Registered once,
// the first time a secure participant is created; Fast DDS owns it.
class SecurityLogTail : public eprosima::fastdds::dds::LogConsumer {
 public:
  static SecurityLogTail* Get() {
    static SecurityLogTail* tail = [] {
      auto* t = new SecurityLogTail();
      eprosima::fastdds::dds::Log::RegisterConsumer(std::unique_ptr<eprosima::fastdds::dds::LogConsumer>(t));
      return t;
    }();
    return tail;
  }
  void Consume(const eprosima::fastdds::dds::Log::Entry& e) override {
    if (e.kind != eprosima::fastdds::dds::Log::Kind::Error) return;
    const std::string cat = e.context.category ? e.context.category : "";
    if (cat.find("SECURITY") == std::string::npos) return;
    std::lock_guard<std::mutex> l(m_);
    lines_.push_back(e.message);
    if (lines_.size() > 4) lines_.pop_front();
  }
  void Clear() {
    eprosima::fastdds::dds::Log::Flush();
    std::lock_guard<std::mutex> l(m_);
    lines_.clear();
  }
  std::string Take() {
    eprosima::fastdds::dds::Log::Flush();
    std::lock_guard<std::mutex> l(m_);
    std::string s;
    for (const auto& x : lines_) s += (s.empty() ? "" : "; ") + x;
    lines_.clear();
    return s;
  }

 private:
  std::mutex m_;
  std::deque<std::string> lines_;
};

}  // namespace

class LpsParticipant::DiscoveryLog : public dds::DomainParticipantListener {
 public:
  void on_participant_discovery(dds::DomainParticipant*, eprosima::fastrtps::rtps::ParticipantDiscoveryInfo&& info) override {
    using S = eprosima::fastrtps::rtps::ParticipantDiscoveryInfo;
    const char* what = info.status == S::DISCOVERED_PARTICIPANT  ? "discovered"
                       : info.status == S::CHANGED_QOS_PARTICIPANT ? "changed"
                       : info.status == S::REMOVED_PARTICIPANT     ? "removed"
                       : info.status == S::DROPPED_PARTICIPANT     ? "dropped (lease expired)"
                                                                   : "ignored";
    if (info.status == S::CHANGED_QOS_PARTICIPANT) return;
    spdlog::debug("DDS participant {} {}, {:.1f} ms after ours was created", info.info.m_participantName.c_str(), what,
                  1e-6 * static_cast<double>((std::chrono::steady_clock::now() - created_).count()));
  }
  void on_publisher_discovery(dds::DomainParticipant*, eprosima::fastrtps::rtps::WriterDiscoveryInfo&& info) override {
    if (writer_discovered_) writer_discovered_(info);
  }
  std::chrono::steady_clock::time_point created_ = std::chrono::steady_clock::now();
  LpsParticipant::WriterDiscovered writer_discovered_;
};

std::unique_ptr<LpsParticipant> LpsParticipant::Create(const NodeOptions& opt, const std::string& name,
                                                       std::string* error, WriterDiscovered writer_discovered,
                                                       double participant_lease_s) {
  if (!LoadQosProfiles(opt.qos_file, error)) return nullptr;
  auto* f = dds::DomainParticipantFactory::get_instance();
  std::unique_ptr<LpsParticipant> p(new LpsParticipant());
  dds::DomainParticipantQos pq;
  if (f->get_participant_qos_from_profile(opt.profiles.participant, pq) != ReturnCode_t::RETCODE_OK)
    pq = dds::PARTICIPANT_QOS_DEFAULT;
  pq.name(name);
  if (participant_lease_s > 0) {
    auto& dc = pq.wire_protocol().builtin.discovery_config;
    dc.leaseDuration = eprosima::fastrtps::Duration_t(participant_lease_s);
    dc.leaseDuration_announcementperiod = eprosima::fastrtps::Duration_t(participant_lease_s / 5);
  }
  const SecurityOptions& sec = opt.security;
  if (sec.enabled) {
#if !HAVE_SECURITY
    *error = "node.security is enabled but this Fast DDS was built without DDS Security (HAVE_SECURITY 0): "
             "install a Fast DDS with security (Debian's libfastrtps2.9 has it)";
    return nullptr;
#endif
    if (const std::string e = CheckSecurityFiles(sec); !e.empty()) {
      *error = e;
      return nullptr;
    }
    for (const auto& [k, v] : SecurityProperties(sec)) pq.properties().properties().emplace_back(k, v);
    SecurityLogTail::Get()->Clear();
  }
  p->discovery_log_ = std::make_unique<DiscoveryLog>();
  p->discovery_log_->writer_discovered_ = std::move(writer_discovered);
  p->participant_ = f->create_participant(static_cast<dds::DomainId_t>(opt.domain_id), pq, p->discovery_log_.get(),
                                          dds::StatusMask::none());
  if (!p->participant_) {
    *error = "cannot create a DDS participant on domain " + std::to_string(opt.domain_id);
    if (sec.enabled) {
      const std::string why = SecurityLogTail::Get()->Take();
      *error += " with DDS Security (plugins PKI-DH, Access-Permissions, AES-GCM-GMAC; identity " +
                sec.identity_certificate + ", permissions " + sec.permissions + "): " +
                (why.empty() ? std::string("the security plugins refused it or are missing (Fast DDS's log above)")
                             : "Fast DDS says: " + why) +
                ". Check that identity_certificate is signed by identity_ca and private_key is its key, that "
                "governance and permissions are signed by permissions_ca, and that the permissions grant this "
                "certificate's subject domain " + std::to_string(opt.domain_id) + " (docs/security.md)";
    }
    return nullptr;
  }
  if (sec.enabled) p->permissions_ = sec.permissions;
  if (sec.enabled)
    spdlog::info("DDS Security on for participant {}: identity {}, permissions {}", name, sec.identity_certificate,
                 sec.permissions);
  struct T {
    dds::TypeSupport ts;
    std::string topic;
    dds::Topic** out;
  };
  T types[] = {{dds::TypeSupport(new msg::TimingPubSubType()), opt.TimingTopic(), &p->timing_},
               {dds::TypeSupport(new msg::PosePubSubType()), opt.PoseTopic(), &p->pose_},
               {dds::TypeSupport(new msg::HealthPubSubType()), opt.HealthTopic(), &p->health_},
               {dds::TypeSupport(new msg::TruthPubSubType()), opt.TruthTopic(), &p->truth_},
               {dds::TypeSupport(new msg::RatePubSubType()), opt.RateTopic(), &p->rate_}};
  for (auto& t : types) {
    if (t.ts.register_type(p->participant_) != ReturnCode_t::RETCODE_OK) {
      *error = "cannot register type " + t.ts.get_type_name();
      return nullptr;
    }
    *t.out = p->participant_->create_topic(t.topic, t.ts.get_type_name(), dds::TOPIC_QOS_DEFAULT);
    if (!*t.out) {
      *error = "cannot create topic " + t.topic;
      return nullptr;
    }
  }
  p->pub_ = p->participant_->create_publisher(dds::PUBLISHER_QOS_DEFAULT);
  p->sub_ = p->participant_->create_subscriber(dds::SUBSCRIBER_QOS_DEFAULT);
  if (!p->pub_ || !p->sub_) {
    *error = "cannot create publisher/subscriber";
    return nullptr;
  }
  return p;
}

LpsParticipant::~LpsParticipant() {
  if (!participant_) return;
  participant_->delete_contained_entities();
  dds::DomainParticipantFactory::get_instance()->delete_participant(participant_);  // before discovery_log_ goes
}

dds::DataWriter* LpsParticipant::CreateWriter(dds::Topic* topic, const std::string& profile,
                                              dds::DataWriterListener* l, const dds::StatusMask& mask,
                                              std::string* error,
                                              const std::function<void(dds::DataWriterQos*)>& adjust) {
  dds::DataWriterQos q;
  if (pub_->get_datawriter_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK) {
    *error = "no data_writer profile '" + profile + "' (is the QoS file loaded?)";
    return nullptr;
  }
  if (adjust) adjust(&q);
  dds::DataWriter* w = pub_->create_datawriter(topic, q, l, mask);
  if (!w) {
    *error = "cannot create a writer on " + topic->get_name() + " with profile " + profile;
    if (!permissions_.empty())
      *error += " (DDS Security: the permissions " + permissions_ + " must allow publishing " + topic->get_name() +
                " and the governance must have a rule for it)";
  }
  return w;
}

dds::DataReader* LpsParticipant::CreateReader(dds::TopicDescription* topic, const std::string& profile,
                                              dds::DataReaderListener* l, const dds::StatusMask& mask,
                                              std::string* error) {
  dds::DataReaderQos q;
  if (sub_->get_datareader_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK) {
    *error = "no data_reader profile '" + profile + "' (is the QoS file loaded?)";
    return nullptr;
  }
  dds::DataReader* r = sub_->create_datareader(topic, q, l, mask);
  if (!r) {
    *error = "cannot create a reader on " + topic->get_name() + " with profile " + profile;
    if (!permissions_.empty())
      *error += " (DDS Security: the permissions " + permissions_ + " must allow subscribing " + topic->get_name() +
                " and the governance must have a rule for it)";
  }
  return r;
}

dds::DataWriter* LpsParticipant::CreateRateWriter(const std::string& profile, std::string* error) {
  dds::DataWriterQos q;
  if (pub_->get_datawriter_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK) {
    spdlog::info("QoS file has no data_writer profile '{}': the gyro writer uses RELIABLE, KEEP_LAST 16", profile);
    q = dds::DATAWRITER_QOS_DEFAULT;
    q.reliability().kind = dds::RELIABLE_RELIABILITY_QOS;
    q.history().kind = dds::KEEP_LAST_HISTORY_QOS;
    q.history().depth = 16;
  }
  dds::DataWriter* w = pub_->create_datawriter(rate_, q, nullptr, dds::StatusMask::none());
  if (!w)
    *error = "cannot create a writer on " + rate_->get_name() +
             (permissions_.empty() ? "" : " (DDS Security: do the permissions " + permissions_ + " allow publishing it?)");
  return w;
}

dds::DataReader* LpsParticipant::CreateRateReader(dds::TopicDescription* topic, const std::string& profile,
                                                  dds::DataReaderListener* l, std::string* error) {
  dds::DataReaderQos q = dds::DATAREADER_QOS_DEFAULT;
  q.reliability().kind = dds::BEST_EFFORT_RELIABILITY_QOS;
  q.history().kind = dds::KEEP_LAST_HISTORY_QOS;
  q.history().depth = 16;
  return CreateReaderOr(topic, profile, q, "the gyro reader uses BEST_EFFORT, KEEP_LAST 16", l, error);
}

dds::DataReader* LpsParticipant::CreateReaderOr(dds::TopicDescription* topic, const std::string& profile,
                                                const dds::DataReaderQos& fallback, const std::string& what,
                                                dds::DataReaderListener* l, std::string* error) {
  dds::DataReaderQos q;
  if (sub_->get_datareader_qos_from_profile(profile, q) != ReturnCode_t::RETCODE_OK) {
    spdlog::info("QoS file has no data_reader profile '{}': {}", profile, what);
    q = fallback;
  }
  dds::DataReader* r = sub_->create_datareader(topic, q, l, dds::StatusMask::all());
  if (!r)
    *error = "cannot create a reader on " + topic->get_name() +
             (permissions_.empty() ? "" : " (DDS Security: do the permissions " + permissions_ + " allow subscribing it?)");
  return r;
}

void LpsParticipant::Delete(dds::DataReader* r) {
  if (r) sub_->delete_datareader(r);
}
void LpsParticipant::Delete(dds::DataWriter* w) {
  if (w) pub_->delete_datawriter(w);
}

void FromMsg(const msg::Timing& m, TimingSample* s) {
  s->transmitter_id = m.transmitter_id();
  s->sweep = m.sweep();
  s->source_stamp_ns = m.source_stamp_ns();
  s->hits.resize(m.hits().size());
  for (size_t i = 0; i < m.hits().size(); ++i) {
    const msg::Hit& h = m.hits()[i];
    s->hits[i] = TimingHit{h.receiver_id(), h.t0(), h.t1(), h.t2()};
  }
}

void ToMsg(const TimingSample& s, msg::Timing* m) {
  m->transmitter_id(s.transmitter_id);
  m->sweep(s.sweep);
  m->source_stamp_ns(s.source_stamp_ns);
  m->hits().resize(s.hits.size());
  for (size_t i = 0; i < s.hits.size(); ++i) {
    msg::Hit& h = m->hits()[i];
    h.receiver_id(s.hits[i].receiver_id);
    h.t0(s.hits[i].t0);
    h.t1(s.hits[i].t1);
    h.t2(s.hits[i].t2);
  }
}

void FromMsg(const msg::Rate& m, RateBatch* b) {
  b->transmitter_id = m.transmitter_id();
  b->source_stamp_ns = m.source_stamp_ns();
  b->samples.resize(m.samples().size());  // reserved to MAX_RATE_SAMPLES by the listener
  for (size_t i = 0; i < m.samples().size(); ++i) {
    const msg::RateSample& r = m.samples()[i];
    b->samples[i].t_ns = r.t_ns();
    b->samples[i].w = Vec3(r.w().x(), r.w().y(), r.w().z());
  }
}

void ToMsg(const RateBatch& b, msg::Rate* m) {
  m->transmitter_id(b.transmitter_id);
  m->source_stamp_ns(b.source_stamp_ns);
  m->samples().resize(std::min<size_t>(b.samples.size(), msg::MAX_RATE_SAMPLES));
  for (size_t i = 0; i < m->samples().size(); ++i) {
    msg::RateSample& r = m->samples()[i];
    r.t_ns(b.samples[i].t_ns);
    r.w().x(b.samples[i].w.x());
    r.w().y(b.samples[i].w.y());
    r.w().z(b.samples[i].w.z());
  }
}

void ToMsg(const PoseOut& p, int64_t stamp_ns, msg::Pose* m) {
  m->transmitter_id(p.transmitter_id);
  m->sweep(p.sweep);
  m->stamp_ns(stamp_ns);
  m->source_stamp_ns(p.source_stamp_ns);
  m->t0_ns(p.t0_ns);
  m->status(static_cast<msg::PoseStatus>(static_cast<uint32_t>(p.status)));
  m->message(p.message.c_str());
  m->chain(p.chain.c_str());
  m->position().x(p.pose.T.x());
  m->position().y(p.pose.T.y());
  m->position().z(p.pose.T.z());
  const Eigen::Quaterniond q = p.pose.Quaternion();
  m->orientation().w(q.w());
  m->orientation().x(q.x());
  m->orientation().y(q.y());
  m->orientation().z(q.z());
  for (int r = 0; r < 6; ++r)
    for (int c = 0; c < 6; ++c) m->covariance()[static_cast<size_t>(6 * r + c)] = p.covariance(r, c);
  m->residual_rms_rad(p.residual_rms_rad);
  m->receivers_used(p.receivers_used);
  m->hits_rejected(p.hits_rejected);
  m->solve_ns(p.solve_ns);
}

Pose PoseOf(const msg::Pose& m) {
  return Pose::FromQuaternion(
      Eigen::Quaterniond(m.orientation().w(), m.orientation().x(), m.orientation().y(), m.orientation().z()),
      Vec3(m.position().x(), m.position().y(), m.position().z()));
}

Pose PoseOf(const msg::Truth& m) {
  return Pose::FromQuaternion(
      Eigen::Quaterniond(m.orientation().w(), m.orientation().x(), m.orientation().y(), m.orientation().z()),
      Vec3(m.position().x(), m.position().y(), m.position().z()));
}

size_t HealthPages(const HealthSnapshot& h) {
  const size_t per = msg::HEALTH_PAGE_TRANSMITTERS;
  return std::max<size_t>(1, (h.transmitters.size() + per - 1) / per);
}

void ToMsg(const HealthSnapshot& h, int64_t stamp_ns, size_t page, msg::Health* m) {
  m->node_name(h.node_name.c_str());
  m->page(static_cast<uint32_t>(page));
  m->pages(static_cast<uint32_t>(HealthPages(h)));
  m->stamp_ns(stamp_ns);
  m->uptime_ns(h.uptime_ns);
  m->samples_in(h.samples_in);
  m->poses_out(h.poses_out);
  m->rejected(h.rejected);
  m->rejected_unknown_transmitter(h.rejected_unknown_transmitter);
  m->last_unknown_transmitter(h.last_unknown_transmitter);
  m->duplicate_source_samples(h.duplicate_source_samples);
  m->samples_lost_in_dds(h.samples_lost_in_dds);
  m->samples_rejected_in_dds(h.samples_rejected_in_dds);
  m->dropped_stale(h.dropped_stale);
  m->dropped_over_rate(h.dropped_over_rate);
  m->sweeps_missed(h.sweeps_missed);
  m->hits_rejected(h.hits_rejected);
  m->rate_samples_in(h.rate_samples_in);
  m->rate_samples_rejected(h.rate_samples_rejected);
  m->requested_deadline_missed(h.requested_deadline_missed);
  m->offered_deadline_missed(h.offered_deadline_missed);
  m->liveliness_lost(h.liveliness_lost);
  m->liveliness_changes(h.liveliness_changes);
  m->alive_timing_writers(h.alive_timing_writers);
  m->reloads_ok(h.reloads_ok);
  m->reloads_failed(h.reloads_failed);
  m->last_reload(h.last_reload.c_str());
  const size_t first = std::min(h.transmitters.size(), page * msg::HEALTH_PAGE_TRANSMITTERS);
  m->transmitters().resize(std::min<size_t>(h.transmitters.size() - first, msg::HEALTH_PAGE_TRANSMITTERS));
  for (size_t i = 0; i < m->transmitters().size(); ++i) {
    const TransmitterHealthSnapshot& t = h.transmitters[first + i];
    msg::TransmitterHealth& o = m->transmitters()[i];
    o.transmitter_id(t.transmitter_id);
    o.chain(t.chain.c_str());
    o.samples_in(t.samples_in);
    o.poses_out(t.poses_out);
    o.poses_ok(t.poses(SolveStatus::OK));
    o.poses_high_residual(t.poses(SolveStatus::HIGH_RESIDUAL));
    o.poses_insufficient_receivers(t.poses(SolveStatus::INSUFFICIENT_RECEIVERS));
    o.poses_degenerate_geometry(t.poses(SolveStatus::DEGENERATE_GEOMETRY));
    o.poses_not_converged(t.poses(SolveStatus::NOT_CONVERGED));
    o.poses_invalid_input(t.poses(SolveStatus::INVALID_INPUT));
    o.poses_ambiguous(t.poses(SolveStatus::AMBIGUOUS));
    o.poses_internal_error(t.poses(SolveStatus::INTERNAL_ERROR));
    o.rejected(t.rejected);
    o.rejected_unknown_receiver(t.rejected_for(RejectReason::UNKNOWN_RECEIVER));
    o.rejected_duplicate_receiver(t.rejected_for(RejectReason::DUPLICATE_RECEIVER));
    o.rejected_time_out_of_range(t.rejected_for(RejectReason::TIME_OUT_OF_RANGE));
    o.rejected_bad_timestamp(t.rejected_for(RejectReason::BAD_TIMESTAMP));
    o.rejected_too_many_hits(t.rejected_for(RejectReason::TOO_MANY_HITS));
    o.dropped_stale(t.dropped_stale);
    o.dropped_over_rate(t.dropped_over_rate);
    o.sweeps_missed(t.sweeps_missed);
    o.sweeps_repeated(t.sweeps_repeated);
    o.sweeps_backwards(t.sweeps_backwards);
    o.sweep_jumps(t.sweep_jumps);
    o.duplicate_source_samples(t.duplicate_source_samples);
    o.duplicate_sources(t.duplicate_sources);
    o.requested_deadline_missed(t.requested_deadline_missed);
    o.offered_deadline_missed(t.offered_deadline_missed);
    o.hits_rejected(t.hits_rejected);
    o.revolutions_with_rejected_hits(t.revolutions_with_rejected_hits);
    o.rate_samples_in(t.rate_samples_in);
    o.rate_samples_rejected(t.rate_samples_rejected);
    o.rate_samples_used(t.rate_samples_used);
    o.rate_samples_late(t.rate_samples_late);
    o.rate_samples_unused(t.rate_samples_unused);
    o.solve_ns_p50(t.solve_ns_p50);
    o.solve_ns_p90(t.solve_ns_p90);
    o.solve_ns_p99(t.solve_ns_p99);
    o.solve_ns_max(t.solve_ns_max);
    o.last_reject(t.last_reject.c_str());
  }
  // Survey monitoring: appended at the end of Health.
  m->survey_flags(h.survey_flags);
  const auto flagged = h.FlaggedReceivers();
  m->flagged_receivers().resize(std::min<size_t>(flagged.size(), msg::MAX_FLAGGED_RECEIVERS));
  for (size_t i = 0; i < m->flagged_receivers().size(); ++i) {
    const SurveyFlagSnapshot& f = flagged[i];
    msg::FlaggedReceiver& o = m->flagged_receivers()[i];
    o.transmitter_id(f.transmitter_id);
    o.receiver_id(f.receiver_id);
    o.displacement().x(f.displacement.x());
    o.displacement().y(f.displacement.y());
    o.displacement().z(f.displacement.z());
    o.statistic(f.statistic);
    o.threshold(f.threshold);
    o.outliers(f.outliers);
    o.excluded(f.excluded);
    o.sweep(f.sweep);
    o.alternatives().clear();
    for (size_t q = 0; q < f.alternatives.size() && q < msg::MAX_FLAG_ALTERNATIVES; ++q)
      o.alternatives().push_back(f.alternatives[q]);
    o.ambiguous(f.ambiguous);
  }
}

const char* StatusName(msg::PoseStatus s) { return ToString(static_cast<SolveStatus>(static_cast<int>(s))); }

}  // namespace lps::node
