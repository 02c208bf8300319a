// DDS glue of lps_node: the timing reader (its listener only converts and
// hands samples to NodeCore::OnTiming, which never solves there), the gyro
// reader (node.rate_input: NodeCore::OnRate), the pose
// writer (a PoseSink), the periodic health writer, and the QoS status
// callbacks (deadline misses, liveliness) feeding health and the log.
//
// Order: Create() (participant, writers) -> NodeCore(sink = this).Start() ->
// StartInput(&core) (reader, health thread). Shutdown: StopInput() (no more
// samples), NodeCore::Stop() (workers joined), then destroy.
#pragma once

#include <lps_node/dds_common.h>
#include <lps_node/node_core.h>
#include <lps_node/qos_watch.h>

#include <atomic>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace lps::node {

class Ros2Output;
class Ros2ImuInput;
class QosWriterListener;

class DdsNode : public PoseSink {
 public:
  static std::unique_ptr<DdsNode> Create(const NodeOptions& opt, std::string* error);
  ~DdsNode() override;

  bool StartInput(NodeCore* core, std::string* error);
  void StopInput();

  void Publish(const PoseOut& pose) override;
  void PublishHealth();

  // The node's own share of the end-to-end latency, over the last
  // kLatencyWindow solved poses: "inside" = timing sample taken from DDS and
  // converted from the IDL type (TimingSample::taken_ns, stamped right after
  // FromMsg) -> pose stamped for writing (validation, dispatch, angles, the
  // chain, pose assembly);
  // "before" = the timing's source_stamp_ns -> taken (the hop into the node,
  // meaningful only when the publisher shares this host's clock). One line
  // for the log ("" before the first solved pose); lps_node logs it at exit.
  static constexpr size_t kLatencyWindow = 4096;
  std::string LatencySummary() const;

  // "" when `transmitters` keyed instances fit the resource limits of the
  // pose writer's profile (and, once StartInput ran, of the timing and gyro
  // readers'); otherwise which profile's max_instances is too small. Checked
  // by lps_node at start and before a reload is applied: beyond the limit
  // DDS would drop a transmitter's samples or poses with no more than a
  // rate-limited log line.
  std::string LimitsError(size_t transmitters) const;

  dds::DataWriter* pose_writer() { return pose_writer_; }
  dds::DataReader* timing_reader() { return timing_reader_; }
  dds::DataReader* rate_reader() { return rate_reader_; }  // nullptr unless node.rate_input
  // The QoS bookkeeping (health's incompatible_qos_*, silent
  // writers) and the ROS 2 output (nullptr unless node.ros2 is on).
  // A matched timing writer is reported silent after this many
  // node.timing_deadline_s without a sample the node took.
  static constexpr int kSilentDeadlines = 5;
  QosWatch& qos() { return qos_; }
  // node.shard: timing / gyro samples of transmitters outside this node's
  // shard, dropped by the readers' content filter (expected: another node
  // serves them; not counted as unknown transmitters).
  uint64_t PoseWritesFailed() const { return pose_writes_failed_.load(std::memory_order_relaxed); }
  uint64_t OutsideShard() const { return outside_shard_.load(std::memory_order_relaxed); }
  uint64_t OutsideShardRate() const { return outside_shard_rate_.load(std::memory_order_relaxed); }
  Ros2Output* ros2() { return ros2_.get(); }
  Ros2ImuInput* ros2_imu() { return ros2_imu_.get(); }

 private:
  class ReaderListener;
  class RateListener;
  class WriterListener;
  class IdFilter;
  DdsNode() = default;
  int PoseInstance(const dds::InstanceHandle_t& h);
  // The pose instance of a transmitter, registered on its first pose (never
  // under inst_m_); HANDLE_NIL beyond kMaxTransmitters instances.
  dds::InstanceHandle_t PoseHandle(int id, msg::Pose* m);
  void HealthLoop();
  void CheckSilentWriters();
  void OnWriterDiscovered(const eprosima::fastrtps::rtps::WriterDiscoveryInfo& w);

  NodeOptions opt_;
  std::unique_ptr<LpsParticipant> part_;
  std::unique_ptr<ReaderListener> reader_listener_;
  std::unique_ptr<RateListener> rate_listener_;
  dds::DataReader* rate_reader_ = nullptr;  // node.rate_input
  std::unique_ptr<IdFilter> rate_filter_;
  dds::ContentFilteredTopic* rate_filtered_ = nullptr;
  std::unique_ptr<WriterListener> writer_listener_;
  std::unique_ptr<IdFilter> id_filter_;
  std::atomic<uint64_t> outside_shard_{0}, outside_shard_rate_{0};  // node.shard: other nodes' samples dropped
  dds::ContentFilteredTopic* timing_filtered_ = nullptr;
  dds::DataReader* timing_reader_ = nullptr;
  dds::DataWriter* pose_writer_ = nullptr;
  dds::DataWriter* health_writer_ = nullptr;
  NodeCore* core_ = nullptr;
  QosWatch qos_;  // used by the listeners only while the entities live (~DdsNode deletes those first)
  std::unique_ptr<QosWriterListener> health_listener_;
  std::unique_ptr<Ros2Output> ros2_;
  std::unique_ptr<Ros2ImuInput> ros2_imu_;  // node.ros2.imu_input (StartInput .. StopInput)

  // Serialises register_instance and write on the pose writer. Fast DDS 2.9's
  // generated PoseTypeSupport::getKey serialises the key into one buffer that
  // is a member of the type support, so two workers writing at once can hash
  // each other's key: the write then fails with PRECONDITION_NOT_MET (the key
  // does not match the handle), and without a handle it would go out on the
  // wrong instance. Lock order: pose_write_m_, then (briefly, released before
  // any DDS call) inst_m_; no Fast DDS callback takes pose_write_m_.
  std::mutex pose_write_m_;
  std::mutex inst_m_;  // guards pose_instances_; never held across a DDS call
  std::vector<std::pair<dds::InstanceHandle_t, int>> pose_instances_;
  LogRateLimit write_fail_log_;
  std::atomic<uint64_t> pose_writes_failed_{0};  // Health.pose_writes_failed

  mutable std::mutex lat_m_;  // guards the two rings (Publish runs on several threads in worker mode)
  std::vector<int64_t> lat_inside_, lat_before_;
  size_t lat_next_ = 0, lat_filled_ = 0;

  std::mutex health_m_;
  std::condition_variable health_cv_;
  bool stop_health_ = false;
  std::thread health_thread_;
};

}  // namespace lps::node
