// Fast DDS side of QosWatch: incompatible-QoS statuses logged by
// policy name and counted, a writer listener for writers that need nothing
// else, and the QoS counters into the Health sample.
#pragma once

#include <lps_node/dds_common.h>
#include <lps_node/qos_watch.h>

#include <string>

namespace lps::node {

QosWatch::Handle ToHandle(const dds::InstanceHandle_t& h);

// Counts the status in *w and logs one warning naming every policy (entity:
// "lps/pose writer"). requested: a reader's status, else a writer's.
void ReportIncompatibleQos(QosWatch* w, const std::string& entity, bool requested,
                           const dds::IncompatibleQosStatus& st);

// Listener of a writer without other needs (health, ROS 2 topics): reports
// its incompatible-QoS events and logs its matches.
class QosWriterListener : public dds::DataWriterListener {
 public:
  QosWriterListener(QosWatch* w, std::string entity) : w_(w), entity_(std::move(entity)) {}
  void on_offered_incompatible_qos(dds::DataWriter*, const dds::OfferedIncompatibleQosStatus& st) override;
  void on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& st) override;

 private:
  QosWatch* w_;
  std::string entity_;
};

// Base of a reader listener that reports its incompatible-QoS events (the
// tools' readers: lps_echo).
class QosReaderListener : public dds::DataReaderListener {
 public:
  QosReaderListener(QosWatch* w, std::string entity) : w_(w), entity_(std::move(entity)) {}
  void on_requested_incompatible_qos(dds::DataReader*, const dds::RequestedIncompatibleQosStatus& st) override;

 private:
  QosWatch* w_;
  std::string entity_;
};

// The issue-16 fields at the end of lps::msg::Health.
void ToMsg(const QosCounters& c, msg::Health* m);

}  // namespace lps::node
