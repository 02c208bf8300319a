// Thin Fast DDS helpers shared by lps_bench_e2e (driver) and lps_bench_echo
// (pass-through baseline). They use the wire types of idl/lps.idl directly
// and the same XML profile names as lps_node (config/lps_qos.xml), so one
// profile file configures all three processes alike.
#pragma once

#include <fastdds/dds/core/condition/WaitSet.hpp>
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/DataWriterListener.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/DataReaderListener.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/Topic.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>

#include <lps.h>
#include <lpsPubSubTypes.h>

#include <cstdio>
#include <ctime>
#include <string>
#include <utility>
#include <vector>

namespace lps::bench {

namespace fdds = eprosima::fastdds::dds;

inline int64_t MonoNs() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

// CLOCK_REALTIME in ns: the clock of the IDL's *_stamp_ns fields.
inline int64_t RealNs() {
  timespec ts;
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

// Participant with the timing and pose topics, one publisher, one subscriber.
struct Dds {
  fdds::DomainParticipant* participant = nullptr;
  fdds::Publisher* pub = nullptr;
  fdds::Subscriber* sub = nullptr;
  fdds::Topic* timing = nullptr;
  fdds::Topic* pose = nullptr;
  fdds::Topic* health = nullptr;  // the node's Health (the driver's loss ledger)
  fdds::TypeSupport timing_type{new lps::msg::TimingPubSubType()};
  fdds::TypeSupport pose_type{new lps::msg::PosePubSubType()};
  fdds::TypeSupport health_type{new lps::msg::HealthPubSubType()};
  std::string qos_file;

  // qos_file "" = Fast DDS defaults. Profiles missing from the file fall back to defaults.
  // properties: added to the participant's (DDS Security: lps::node::SecurityProperties).
  bool Create(int domain, const std::string& qos, const std::string& prefix, std::string* error,
              const std::vector<std::pair<std::string, std::string>>& properties = {}) {
    auto* f = fdds::DomainParticipantFactory::get_instance();
    qos_file = qos;
    if (!qos.empty() && f->load_XML_profiles_file(qos) != ReturnCode_t::RETCODE_OK) {
      *error = "cannot load QoS profiles " + qos;
      return false;
    }
    fdds::DomainParticipantQos pq = fdds::PARTICIPANT_QOS_DEFAULT;
    if (!qos.empty() && f->get_participant_qos_from_profile("lps_participant", pq) != ReturnCode_t::RETCODE_OK)
      pq = fdds::PARTICIPANT_QOS_DEFAULT;
    for (const auto& [k, v] : properties) pq.properties().properties().emplace_back(k, v);
    participant = f->create_participant(domain, pq);
    if (!participant) return *error = "cannot create participant" + std::string(properties.empty() ? "" : " (with DDS Security: see Fast DDS's log)"), false;
    timing_type.register_type(participant);
    pose_type.register_type(participant);
    health_type.register_type(participant);
    timing = participant->create_topic(prefix + "timing", timing_type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    pose = participant->create_topic(prefix + "pose", pose_type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    health = participant->create_topic(prefix + "health", health_type.get_type_name(), fdds::TOPIC_QOS_DEFAULT);
    pub = participant->create_publisher(fdds::PUBLISHER_QOS_DEFAULT);
    sub = participant->create_subscriber(fdds::SUBSCRIBER_QOS_DEFAULT);
    if (!timing || !pose || !health || !pub || !sub) return *error = "cannot create topics", false;
    return true;
  }
  fdds::DataWriter* Writer(fdds::Topic* t, const std::string& profile, fdds::DataWriterListener* l = nullptr) {
    fdds::DataWriter* w = nullptr;
    if (!qos_file.empty()) w = pub->create_datawriter_with_profile(t, profile, l, fdds::StatusMask::all());
    if (!w) w = pub->create_datawriter(t, fdds::DATAWRITER_QOS_DEFAULT, l, fdds::StatusMask::all());
    return w;
  }
  fdds::DataReader* Reader(fdds::Topic* t, const std::string& profile, fdds::DataReaderListener* l = nullptr,
                          const fdds::StatusMask& mask = fdds::StatusMask::all()) {
    fdds::DataReader* r = nullptr;
    if (!qos_file.empty()) r = sub->create_datareader_with_profile(t, profile, l, mask);
    if (!r) r = sub->create_datareader(t, fdds::DATAREADER_QOS_DEFAULT, l, mask);
    return r;
  }
  ~Dds() {
    if (participant) {
      participant->delete_contained_entities();
      fdds::DomainParticipantFactory::get_instance()->delete_participant(participant);
    }
  }
};

}  // namespace lps::bench
