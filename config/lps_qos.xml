<?xml version="1.0" encoding="UTF-8" ?>
<!--
  LPS QoS profiles (Fast DDS 2.9 XML). Loaded explicitly by lps_node,
  lps_sim_pub and lps_echo (node.qos_file in the YAML), never implicitly.

  Deadlines: only the pose writer offers one (50 ms, about 1.5 revolutions at
  30 rev/s): the contract to subscribers, who may request any deadline >= it
  (default readers request none). The node's timing deadline is its own
  (node.timing_deadline_s, counted in Health as requested_deadline_missed),
  not a DDS deadline: Fast DDS restarts a deadline timer on every sample,
  waking its event thread on the latency path, about 50-120 us per round trip
  with deadlines on the timing writer, timing reader and pose reader
  (bench/README.md, variant dds_deadlines). A hub writer offering a deadline
  still matches this reader. For faster transmitters shorten the pose
  writer's period and node.timing_deadline_s; for slower ones lengthen them.

  Reliability: writers RELIABLE, LPS's own readers (timing, pose) BEST_EFFORT,
  the pairing Fast DDS's defaults make. A RELIABLE writer serves readers of
  either kind, so every subscriber matches: ROS 2 default (reliable) and
  "sensor data" (best-effort) pose subscribers alike. A BEST_EFFORT timing
  reader also matches best-effort hub writers, which a RELIABLE one would not.
  A lost revolution is counted (Health sweeps_missed) instead of repaired: a
  repair comes a NACK round trip (or a heartbeat period, 3 s by default)
  later, when a newer revolution has already been solved, so it would not
  improve the served pose. Measured: the RELIABLE readers cost about
  150-250 us per round trip at 30 Hz here (bench/README.md, variant
  reliable_readers). A deployment that logs every revolution should log the
  timing topic with its own RELIABLE reader, or set this one to RELIABLE.
  History KEEP_LAST (per instance = per transmitter). Liveliness AUTOMATIC with
  a finite lease (1 s) offered by LPS's writers so a vanished node or hub is
  noticed.

  Any sane writer matches the timing reader (issue 16, docs/ros2.md): it
  requests BEST_EFFORT, VOLATILE, AUTOMATIC liveliness with an INFINITE lease
  and no deadline, the weakest of each, so default-QoS writers of Fast DDS
  and Cyclone DDS (RELIABLE, infinite lease) and best-effort ones all match.
  A writer's own finite lease is still tracked (timing writers alive in
  health), and the node's timing deadline finds a silent hub. The one thing
  it cannot accept is XCDR2: Fast DDS 2.9 with Fast CDR 1.0 reads XCDR1
  only, so an XCDR2 writer is refused (logged as DATA_REPRESENTATION,
  counted in health incompatible_qos_data_representation).

  ROS 2 (node.ros2, docs/ros2.md): lps_ros2_writer is what rclcpp's default
  publisher offers (RELIABLE, VOLATILE, KEEP_LAST 10), so both ROS 2
  subscriber profiles match: default (reliable, keep last 10) and sensor
  data (best effort, keep last 5). lps_ros2_tf_writer mirrors tf2's
  broadcaster (KEEP_LAST 100).

Resource limits: up to 2048 instances (transmitters) per keyed topic (the
node's limit, lps_node/node_options.h kMaxTransmitters = idl/lps.idl
MAX_TRANSMITTERS; the node checks at start that every configured transmitter
fits these profiles, and names the profile to raise otherwise). max_samples
is max_instances x max_samples_per_instance, as Fast DDS requires; it is a
bound, not an allocation (allocated_samples is what is preallocated). Health is paged, 256 transmitters per sample
(HEALTH_PAGE_TRANSMITTERS, one instance per page: at most 8 pages, well
inside the health profiles' 256 instances); its samples (up to ~100 kB) use
DYNAMIC_REUSABLE payloads sized by the data, not preallocated at the bound. More keys than this on the timing topic are
rejected by the node's reader (counted: Health samples_rejected_in_dds). Fast
DDS's default of 10 instances lost 90 % of the poses with 100 transmitters
(bench/README.md). Transport: UDPv4 only (any DDS on any host matches it). With
Fast DDS's default SHM + UDPv4, a node restarted after a SIGKILL got its first
pose 1.1-2.8 s after its start (median 2.3 s; issue 14 asks for 1 s): the new
process reuses the dead one's shared-memory ports, whose files a SIGKILL leaves
behind, and endpoint matching over them stalls. UDPv4 only: 0.18-0.39 s
(median 0.22 s), for about 0.1 ms more end-to-end latency on one host
(bench/e2e/RESTART.md). For the lowest same-host latency, a deployment that
never restarts hard can use bench/e2e/profiles/baseline.xml's participant
(SHM + UDPv4) or shm.xml (SHM only).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <!-- Intra-process delivery off: two participants of one process (the
       in-process DDS tests: node and peer) talk over the transport as two
       processes do. With Fast DDS 2.9's default (FULL) their liveliness
       announcements took each other's PDP mutex in opposite orders and a
       writer's deletion then hung for ever (node_dds_test, 2026-12-15; an
       ABBA deadlock in WLP that upstream fixed after 2.9, Fast-DDS pull
       request 3115). lps_node has one participant: nothing changes for it. -->
  <library_settings>
    <intraprocess_delivery>OFF</intraprocess_delivery>
  </library_settings>
  <profiles>
    <!-- Discovery (bench/e2e/RESTART.md): a restarted node must be found
         within a fraction of a second. Fast DDS's defaults (5 initial
         announcements 100 ms apart, then one every 3 s, 20 s lease) left a
         restarted node undiscovered for up to 3 s when its initial
         announcements went unanswered, and its killed predecessor known for
         20 s. Here: 10 initial announcements 20 ms apart, then one every
         250 ms (a few hundred bytes each), and a 2 s lease, so a vanished
         participant is dropped within 2 s. -->
    <transport_descriptors>
      <transport_descriptor><transport_id>lps_udp</transport_id><type>UDPv4</type></transport_descriptor>
    </transport_descriptors>
    <participant profile_name="lps_participant">
      <rtps>
        <name>lps</name>
        <userTransports><transport_id>lps_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>2</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
            <initialAnnouncements><count>10</count><period><sec>0</sec><nanosec>20000000</nanosec></period></initialAnnouncements>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- Hub (or lps_sim_pub) -> node -->
    <data_writer profile_name="lps_timing_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos>
          <resourceLimitsQos><max_samples>8192</max_samples><max_instances>2048</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>1024</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period>
        </liveliness>
      </qos>
    </data_writer>
    <data_reader profile_name="lps_timing_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos>
          <resourceLimitsQos><max_samples>8192</max_samples><max_instances>2048</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>1024</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <!-- Infinite lease (the default): a reader's lease is the longest it
             accepts, and default-QoS writers offer an infinite one. -->
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>DURATION_INFINITY</sec><nanosec>DURATION_INFINITY</nanosec></lease_duration>
        </liveliness>
      </qos>
    </data_reader>

    <!-- Node -> users -->
    <data_writer profile_name="lps_pose_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos>
          <resourceLimitsQos><max_samples>2048</max_samples><max_instances>2048</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>256</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <deadline><period><sec>0</sec><nanosec>50000000</nanosec></period></deadline>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period>
        </liveliness>
      </qos>
    </data_writer>
    <!-- lps_echo and tests: best-effort like the timing reader, deep history, no deadline (see above) -->
    <data_reader profile_name="lps_pose_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos>
          <resourceLimitsQos><max_samples>131072</max_samples><max_instances>2048</max_instances><max_samples_per_instance>64</max_samples_per_instance><allocated_samples>1024</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_reader>

    <!-- Hot standby (node.standby, docs/node.md "Hot standby"): two nodes
         serve the same transmitters; the pose writer is OWNERSHIP EXCLUSIVE
         (its strength comes from node.standby.ownership_strength) so an
         EXCLUSIVE reader takes each transmitter's poses from the strongest
         writer whose liveliness is alive. Failover time is about the lease
         plus one revolution: the reader drops the dead primary when its
         lease runs out (last announcement + lease), and the standby's next
         pose is then accepted. 50 ms lease, announced every 10 ms (one small
         participant message per period for all AUTOMATIC writers): a kill to
         the standby's first pose takes at most about 50 + 33 ms at 30 rev/s.
         node.standby.liveliness_lease_s overrides the lease (announcement
         = lease / 5). A reader's requested lease must be >= the writer's
         offer: the readers here request none (infinite), as do ROS 2's and
         Cyclone's defaults. Everything else as lps_pose_writer. -->
    <data_writer profile_name="lps_pose_writer_exclusive">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos>
          <resourceLimitsQos><max_samples>2048</max_samples><max_instances>2048</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>256</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <ownership><kind>EXCLUSIVE</kind></ownership>
        <deadline><period><sec>0</sec><nanosec>50000000</nanosec></period></deadline>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>0</sec><nanosec>50000000</nanosec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>10000000</nanosec></announcement_period>
        </liveliness>
      </qos>
    </data_writer>
    <!-- The reader of a standby pair's poses (lps_echo with a node.standby
         configuration, tests, bench): lps_pose_reader with OWNERSHIP
         EXCLUSIVE. Ownership kinds must be equal to match: a SHARED reader
         does not match an EXCLUSIVE writer, nor the other way round. -->
    <data_reader profile_name="lps_pose_reader_exclusive">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos>
          <resourceLimitsQos><max_samples>131072</max_samples><max_instances>2048</max_instances><max_samples_per_instance>64</max_samples_per_instance><allocated_samples>1024</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <ownership><kind>EXCLUSIVE</kind></ownership>
        <!-- Fast DDS 2.9 watches a matched writer's liveliness with the
             READER's requested lease, and only when it is finite: with an
             infinite one a killed primary kept its instances until its
             participant's lease (2 s) ran out. Requested = the writer's
             offer (a reader's lease must be >= the writer's to match). -->
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>0</sec><nanosec>50000000</nanosec></lease_duration>
        </liveliness>
      </qos>
    </data_reader>

    <data_writer profile_name="lps_health_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos>
          <resourceLimitsQos><max_samples>256</max_samples><max_instances>256</max_instances><max_samples_per_instance>1</max_samples_per_instance><allocated_samples>1</allocated_samples></resourceLimitsQos>
      </topic>
      <historyMemoryPolicy>DYNAMIC_REUSABLE</historyMemoryPolicy>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>5</sec><nanosec>0</nanosec></lease_duration>
          <announcement_period><sec>1</sec><nanosec>0</nanosec></announcement_period>
        </liveliness>
      </qos>
    </data_writer>
    <data_reader profile_name="lps_health_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos>
          <resourceLimitsQos><max_samples>1024</max_samples><max_instances>256</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>4</allocated_samples></resourceLimitsQos>
      </topic>
      <historyMemoryPolicy>DYNAMIC_REUSABLE</historyMemoryPolicy>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
    </data_reader>

    <!-- Gyro on the transmitter (robot -> node), optional: the tracker's
         angular-rate input. Several Rate samples may arrive per revolution;
         the reader keeps 16 per transmitter until its listener takes them.
         No liveliness requirement (a gyro that stops only costs accuracy). -->
    <data_writer profile_name="lps_rate_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos>
          <resourceLimitsQos><max_samples>32768</max_samples><max_instances>2048</max_instances><max_samples_per_instance>16</max_samples_per_instance><allocated_samples>256</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_writer>
    <data_reader profile_name="lps_rate_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos>
          <resourceLimitsQos><max_samples>32768</max_samples><max_instances>2048</max_instances><max_samples_per_instance>16</max_samples_per_instance><allocated_samples>256</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_reader>

    <!-- ROS 2 output (node.ros2): rclcpp's default publisher QoS. Keyless
         topics, one per transmitter: KEEP_LAST 10 is per topic. -->
    <data_writer profile_name="lps_ros2_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>10</depth></historyQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_writer>
    <data_writer profile_name="lps_ros2_tf_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>100</depth></historyQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_writer>

    <!-- ROS 2 IMU input (node.ros2.imu_input): best effort matches both
         rclcpp's default (reliable) and sensor-data (best effort) IMU
         publishers; no deadline (an IMU is optional), no liveliness lease
         requested. Optional in a QoS file: without it the node uses this. -->
    <data_reader profile_name="lps_ros2_imu_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos>
      </topic>
      <qos>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_reader>

    <!-- Simulated truth (lps_sim_pub -> lps_echo, tests) -->
    <data_writer profile_name="lps_truth_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos>
          <resourceLimitsQos><max_samples>131072</max_samples><max_instances>2048</max_instances><max_samples_per_instance>64</max_samples_per_instance><allocated_samples>1024</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_writer>
    <data_reader profile_name="lps_truth_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos>
          <resourceLimitsQos><max_samples>131072</max_samples><max_instances>2048</max_instances><max_samples_per_instance>64</max_samples_per_instance><allocated_samples>1024</allocated_samples></resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_reader>
  </profiles>
</dds>
