// Fast DDS plumbing shared by lps_node, lps_sim_pub, lps_echo and the tests:
// XML QoS profiles (loaded explicitly), a participant with the four LPS
// topics (and the gyro's), entity creation by profile, and conversions between the wire types
// (idl/lps.idl) and the node's plain types.
#pragma once

#include <lps_node/health.h>
#include <lps_node/node_options.h>
#include <lps_node/sample.h>

#include <fastdds/dds/core/status/StatusMask.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/domain/DomainParticipantListener.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/ContentFilteredTopic.hpp>
#include <fastdds/dds/topic/IContentFilter.hpp>
#include <fastdds/dds/topic/IContentFilterFactory.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <lps.h>
#include <lpsPubSubTypes.h>

#include <functional>
#include <memory>
#include <string>

namespace lps::node {

namespace dds = eprosima::fastdds::dds;

// Loads a Fast DDS XML profiles file once per process. "" is a no-op.
bool LoadQosProfiles(const std::string& file, std::string* error);

// A participant on opt.domain_id with the LPS topics (types registered),
// one publisher and one subscriber. Deletes everything it created.
class LpsParticipant {
 public:
  // Loads opt.qos_file, creates the participant with opt.profiles.participant
  // (default QoS when that profile does not exist) named `name`.
  // writer_discovered, if given, is called (discovery thread) for every
  // remote writer discovered, changed or removed, from the start.
  using WriterDiscovered = std::function<void(const eprosima::fastrtps::rtps::WriterDiscoveryInfo&)>;
  // participant_lease_s > 0 (node.standby): the participant's discovery
  // lease and announcement period (lease / 5) are set from it; Fast DDS 2.9
  // hands an instance's ownership to the next writer only when the owner is
  // unmatched, i.e. when its participant's lease runs out.
  static std::unique_ptr<LpsParticipant> Create(const NodeOptions& opt, const std::string& name, std::string* error,
                                                WriterDiscovered writer_discovered = {},
                                                double participant_lease_s = 0);
  ~LpsParticipant();

  // adjust, when given, edits the profile's QoS before the writer is
  // created (node.standby's ownership strength and liveliness lease).
  dds::DataWriter* CreateWriter(dds::Topic* topic, const std::string& profile, dds::DataWriterListener* l,
                                const dds::StatusMask& mask, std::string* error,
                                const std::function<void(dds::DataWriterQos*)>& adjust = {});
  dds::DataReader* CreateReader(dds::TopicDescription* topic, const std::string& profile, dds::DataReaderListener* l,
                                const dds::StatusMask& mask, std::string* error);
  // The gyro topic's entities: with the profile when the QoS file has it,
  // otherwise (an older QoS file) with the QoS named in the log line.
  dds::DataWriter* CreateRateWriter(const std::string& profile, std::string* error);
  dds::DataReader* CreateRateReader(dds::TopicDescription* topic, const std::string& profile, dds::DataReaderListener* l, std::string* error);
  // A reader for an optional input (the gyro, the ROS 2 IMU): `profile` when
  // the QoS file has it, otherwise `fallback` (`what` names it in the log line).
  dds::DataReader* CreateReaderOr(dds::TopicDescription* topic, const std::string& profile,
                                  const dds::DataReaderQos& fallback, const std::string& what,
                                  dds::DataReaderListener* l, std::string* error);
  // Deletes one entity early (listeners stop before the caller's state goes).
  void Delete(dds::DataReader* r);
  void Delete(dds::DataWriter* w);

  dds::DomainParticipant* participant() { return participant_; }
  dds::Topic* timing() { return timing_; }
  dds::Topic* pose() { return pose_; }
  dds::Topic* health() { return health_; }
  dds::Topic* truth() { return truth_; }
  dds::Topic* rate() { return rate_; }

 private:
  LpsParticipant() = default;
  // Logs (debug level, with the time since the participant was created) each
  // remote participant discovered or lost: where a start-up's time goes.
  class DiscoveryLog;
  std::unique_ptr<DiscoveryLog> discovery_log_;
  dds::DomainParticipant* participant_ = nullptr;
  dds::Publisher* pub_ = nullptr;
  dds::Subscriber* sub_ = nullptr;
  dds::Topic *timing_ = nullptr, *pose_ = nullptr, *health_ = nullptr, *truth_ = nullptr, *rate_ = nullptr;
  std::string permissions_;  // with DDS Security: the permissions file, named when an entity is refused
};

// Conversions.
void FromMsg(const msg::Timing& m, TimingSample* s);
void ToMsg(const TimingSample& s, msg::Timing* m);
void ToMsg(const PoseOut& p, int64_t stamp_ns, msg::Pose* m);
void FromMsg(const msg::Rate& m, RateBatch* b);
void ToMsg(const RateBatch& b, msg::Rate* m);  // at most MAX_RATE_SAMPLES of b.samples
Pose PoseOf(const msg::Pose& m);
Pose PoseOf(const msg::Truth& m);
// Health is paged (idl/lps.idl HEALTH_PAGE_TRANSMITTERS transmitters per
// sample): HealthPages(h) samples, page 0..pages-1, each with the node-wide
// counters and its slice of h.transmitters (configuration order).
size_t HealthPages(const HealthSnapshot& h);
void ToMsg(const HealthSnapshot& h, int64_t stamp_ns, size_t page, msg::Health* m);
const char* StatusName(msg::PoseStatus s);

}  // namespace lps::node
