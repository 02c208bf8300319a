// The `node:` section of the LPS configuration (Config::node), parsed with
// the same "file:line: field: what" errors as the rest of the configuration.
//
//   node:
//     name: lps_node                 # health instance key and participant name
//     domain_id: 0
//     topic_prefix: "lps/"           # topics <prefix>timing, pose, health, truth
//     qos_file: lps_qos.xml          # Fast DDS XML profiles, relative to the YAML file
//     dispatch: worker               # worker: a solver thread per transmitter (parallel, a wake-up per
//                                    #   revolution); inline: solve on the DDS receive thread (lowest
//                                    #   latency, one core, no queue). See lps_node/dispatcher.h.
//     queue_depth: 2                 # worker mode: revolutions queued per transmitter before the oldest is dropped
//     pool_threads: 0                # pool mode: solver threads shared by all transmitters (0: two per core)
//     max_hits: 64                   # more hits in one sample => rejected (TOO_MANY_HITS)
//     max_strobe_spread_ns: 1000     # hits of one sample must share the strobe t0 within this
//     health_period_s: 1.0
//     timing_deadline_s: 0.05        # a transmitter silent this long misses a deadline (health); 0 = off
//     prewarm_lead_s: 0.001          # warm each chain this long before its next revolution; 0 = off
//     rate_input: true               # subscribe to <prefix>rate (gyro samples, the tracker's input)
//     log_level: info                # trace, debug, info, warn, error
//     profiles: {participant: lps_participant, timing_reader: lps_timing_reader, ...}
//     shard:                         # optional: serve only these configured transmitters (docs/node.md "Shards")
//       ids: [1, 2, 5]               #   a list, and/or
//       ranges: [[1, 250]]           #   inclusive id ranges; the union is the shard
//     standby:                       # optional: hot standby (docs/node.md "Hot standby"): EXCLUSIVE pose ownership
//       ownership_strength: 20       #   the higher serves, the other is the standby (required)
//       liveliness_lease_s: 0.05     #   pose writer's liveliness and participant lease (default 50 ms)
//     ros2:                          # optional: ROS 2 wire types on rt/ topics (docs/ros2.md)
//       namespace: /lps              # ROS namespace: topics <namespace>/tx<id>/pose and .../twist
//       frame_id: map                # header.frame_id: the navigation frame N
//       child_frame_id: lps_tx{id}   # the transmitter's frame ({id}: its id) in /tf
//       publish_twist: true          # TwistWithCovarianceStamped when the estimator has a twist
//       publish_tf: false            # tf2_msgs/TFMessage on /tf
//       imu_input: true              # read sensor_msgs/Imu on <namespace>/tx<id>/imu as the gyro input
//     security: {...}                # optional: DDS Security (lps_node/security_options.h, docs/security.md)
#pragma once

#include <lps/config.h>
#include <lps_node/security_options.h>

#include <cstdint>
#include <string>
#include <vector>

namespace lps::node {

// Most transmitters one node serves: the QoS instance limit of the shipped
// profiles' keyed topics (config/lps_qos.xml max_instances; a QoS file with
// less is refused at start, naming the profile) and idl/lps.idl
// MAX_TRANSMITTERS. Health is paged (HEALTH_PAGE_TRANSMITTERS per sample), so
// it carries all of them. A configuration with more is rejected.
constexpr int kMaxTransmitters = 2048;
// Most hits (receivers) of one revolution any solver gets: node.max_hits is
// at most this, and the validator rejects larger samples as TOO_MANY_HITS
// (the wire bound MAX_HITS is larger, so they reach the validator).
constexpr int kMaxHitsLimit = 64;

struct QosProfiles {
  std::string participant = "lps_participant";
  std::string timing_reader = "lps_timing_reader";
  std::string timing_writer = "lps_timing_writer";
  std::string pose_writer = "lps_pose_writer";
  std::string pose_reader = "lps_pose_reader";
  // node.standby: the pose writer with OWNERSHIP EXCLUSIVE and a short
  // liveliness lease, and the reader that matches it (EXCLUSIVE too).
  std::string pose_writer_exclusive = "lps_pose_writer_exclusive";
  std::string pose_reader_exclusive = "lps_pose_reader_exclusive";
  std::string health_writer = "lps_health_writer";
  std::string health_reader = "lps_health_reader";
  std::string truth_writer = "lps_truth_writer";
  std::string truth_reader = "lps_truth_reader";
  std::string rate_writer = "lps_rate_writer";  // optional in the QoS file: default QoS when absent
  std::string rate_reader = "lps_rate_reader";
  std::string ros2_writer = "lps_ros2_writer";        // ROS 2 pose and twist topics
  std::string ros2_tf_writer = "lps_ros2_tf_writer";  // /tf
  std::string ros2_imu_reader = "lps_ros2_imu_reader";  // <ns>/tx<id>/imu (optional in the QoS file)
};

// The `node.ros2:` section (docs/ros2.md): the node also publishes
// each OK pose as geometry_msgs/PoseWithCovarianceStamped, the tracker's
// twist as geometry_msgs/TwistWithCovarianceStamped and optionally /tf, with
// ROS 2's DDS topic and type names (idl/ros2/ros2_msgs.idl).
struct Ros2Options {
  bool enabled = false;         // the section is present and not `enabled: false`
  std::string ns = "/lps";      // ROS namespace ("/" = none)
  std::string frame_id = "map";
  std::string child_frame_id = "lps_tx{id}";
  bool publish_twist = true;
  bool publish_tf = false;
  bool imu_input = true;        // subscribe to <ns>/tx<id>/imu (sensor_msgs/Imu): the tracker's gyro input
  std::vector<int> transmitter_ids;  // the configured transmitters (one pose and twist topic each)

  // ROS topic names, and the DDS topic names ("rt" + ROS name).
  std::string RosPoseTopic(int id) const;   // <ns>/tx<id>/pose
  std::string RosTwistTopic(int id) const;  // <ns>/tx<id>/twist
  std::string RosImuTopic(int id) const;    // <ns>/tx<id>/imu
  static std::string DdsTopic(const std::string& ros_topic) { return "rt" + ros_topic; }
  std::string ChildFrame(int id) const;     // child_frame_id with {id} replaced
};

// The `node.shard:` section: the transmitters this node serves,
// a list of ids and/or inclusive ranges. Configured transmitters outside it
// are not served (ApplyShard), and the timing and gyro readers' content
// filter drops their samples inside DDS.
struct ShardOptions {
  bool enabled = false;
  std::vector<int> ids;
  std::vector<std::pair<int, int>> ranges;  // inclusive, first <= second
  // The configured transmitters outside the shard, sorted (ApplyShard
  // fills it): another node's, where an id configured nowhere is unknown.
  std::vector<int> served_elsewhere;
  bool Contains(int id) const;              // true when !enabled
  bool ServedElsewhere(int id) const;       // configured, outside the shard
  std::string Describe() const;             // "ids [1, 2, 5], ranges [1-250]" or "all transmitters"
};

// The `node.standby:` section: hot standby. The pose writer uses
// the exclusive profile with this strength (DDS OWNERSHIP EXCLUSIVE): readers
// requesting EXCLUSIVE get each transmitter's poses from the strongest alive
// writer only, and from the next one within the liveliness lease after it
// dies.
struct StandbyOptions {
  bool enabled = false;
  int32_t ownership_strength = 0;
  // The pose writer's liveliness lease and the participant's discovery
  // lease (announcements every lease / 5): the failover time is about this
  // plus one revolution (docs/node.md).
  double liveliness_lease_s = 0.05;
};

// Where solving runs (node.dispatch; lps_node/dispatcher.h).
enum class DispatchMode { WORKER, INLINE, POOL };
const char* DispatchModeName(DispatchMode m);                    // "worker", "inline", "pool"
bool ParseDispatchMode(const std::string& s, DispatchMode* m);  // false: unknown name

struct NodeOptions {
  std::string name = "lps_node";
  int domain_id = 0;
  std::string topic_prefix = "lps/";
  std::string qos_file;  // absolute or relative to the working directory after parsing; "" = none
  QosProfiles profiles;
  DispatchMode dispatch = DispatchMode::WORKER;
  int queue_depth = 2;
  int pool_threads = 0;  // dispatch: pool: solver threads (0: two per core)
  int max_hits = 64;
  int64_t max_strobe_spread_ns = 1000;
  double health_period_s = 1.0;
  // The node's own timing deadline (HealthRegistry::CheckTimingDeadlines):
  // about 1.5 revolutions at 30 rev/s. It replaces a DDS deadline on the
  // timing reader, which costs latency on every sample (bench/README.md).
  double timing_deadline_s = 0.05;
  // Pre-warming (lps_node/dispatcher.h): each transmitter's chain runs, on a
  // twin pipeline, on its previous revolution this long before the next one
  // is due, so the real solve finds warm caches. 0 = off.
  double prewarm_lead_s = 0.001;
  // Flood guard: a transmitter's samples arriving faster than
  // this many times its revolution rate, sustained (a burst of
  // Dispatcher::kRateBurst passes), are dropped before any work and counted
  // (health dropped_over_rate), so that one flooding source costs the others
  // neither CPU nor, in inline dispatch, their place on the receive thread.
  // 0 = off.
  double max_rate_factor = 3;
  // Subscribe to <prefix>rate, the gyro on the transmitter (idl/lps.idl
  // Rate): the tracker's angular-rate input (docs/tracking.md).
  bool rate_input = true;
  std::string log_level = "info";
  Ros2Options ros2;
  SecurityOptions security;  // node.security: DDS Security for every LpsParticipant
  ShardOptions shard;
  StandbyOptions standby;
  // The pose writer's profile: the exclusive one with node.standby.
  const std::string& PoseWriterProfile() const {
    return standby.enabled ? profiles.pose_writer_exclusive : profiles.pose_writer;
  }
  // The profile of a pose reader that matches this node's pose writer.
  const std::string& PoseReaderProfile() const {
    return standby.enabled ? profiles.pose_reader_exclusive : profiles.pose_reader;
  }

  std::string TimingTopic() const { return topic_prefix + "timing"; }
  std::string PoseTopic() const { return topic_prefix + "pose"; }
  std::string HealthTopic() const { return topic_prefix + "health"; }
  std::string TruthTopic() const { return topic_prefix + "truth"; }
  std::string RateTopic() const { return topic_prefix + "rate"; }
};

// Throws ConfigError. A missing section gives the defaults; qos_file, when
// relative, is resolved against the directory of cfg.path. When the section
// has no qos_file, lps_qos.xml beside the YAML file is used if it exists.
NodeOptions ParseNodeOptions(const Config& cfg);

// Removes the configured transmitters outside opt.shard from cfg (and from
// opt.ros2's list); returns the removed ids, which opt.shard.served_elsewhere
// keeps (sorted). Throws ConfigError naming
// node.shard when the shard leaves none of the configured transmitters.
std::vector<int> ApplyShard(NodeOptions* opt, Config* cfg);

}  // namespace lps::node
