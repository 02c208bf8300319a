#include <lps_node/dds_qos.h>

#include <spdlog/spdlog.h>

#include <cstring>

namespace lps::node {

QosWatch::Handle ToHandle(const dds::InstanceHandle_t& h) {
  QosWatch::Handle o;
  for (size_t i = 0; i < o.size(); ++i) o[i] = h.value[i];
  return o;
}

void ReportIncompatibleQos(QosWatch* w, const std::string& entity, bool requested,
                           const dds::IncompatibleQosStatus& st) {
  std::vector<std::pair<uint32_t, uint32_t>> counts;
  counts.reserve(st.policies.size());
  for (const auto& p : st.policies)
    if (p.count > 0) counts.emplace_back(static_cast<uint32_t>(p.policy_id), p.count);
  const std::string line = w->OnIncompatible(entity, requested, counts, static_cast<uint32_t>(st.last_policy_id),
                                             st.total_count_change);
  spdlog::warn("{} ({} such event(s) on it so far)", line, st.total_count);
}

void QosWriterListener::on_offered_incompatible_qos(dds::DataWriter*, const dds::OfferedIncompatibleQosStatus& st) {
  ReportIncompatibleQos(w_, entity_, false, st);
}

void QosWriterListener::on_publication_matched(dds::DataWriter*, const dds::PublicationMatchedStatus& st) {
  spdlog::info("{}: {} reader(s) matched", entity_, st.current_count);
}

void QosReaderListener::on_requested_incompatible_qos(dds::DataReader*,
                                                      const dds::RequestedIncompatibleQosStatus& st) {
  ReportIncompatibleQos(w_, entity_, true, st);
}

void ToMsg(const QosCounters& c, msg::Health* m) {
  m->incompatible_qos(c.incompatible_qos);
  m->incompatible_qos_durability(c.durability);
  m->incompatible_qos_deadline(c.deadline);
  m->incompatible_qos_liveliness(c.liveliness);
  m->incompatible_qos_reliability(c.reliability);
  m->incompatible_qos_ownership(c.ownership);
  m->incompatible_qos_destination_order(c.destination_order);
  m->incompatible_qos_presentation(c.presentation);
  m->incompatible_qos_data_representation(c.data_representation);
  m->incompatible_qos_other(c.other);
  m->last_incompatible_qos(c.last_incompatible_qos.c_str());
  m->rejected_encoding(c.rejected_encoding);
  m->silent_timing_writers(c.silent_timing_writers);
  m->silent_timing_writer_reports(c.silent_timing_writer_reports);
}

}  // namespace lps::node
