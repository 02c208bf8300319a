<?xml version="1.0" encoding="UTF-8" ?>
<!-- lps_bench_pingpong QoS (bench/e2e/pingpong). Profile NAME has a data_writer NAME_writer and a
     data_reader NAME_reader; both processes use the same pair for their writer and reader.
     All: KEEP_LAST 4, VOLATILE, PREALLOCATED_WITH_REALLOC history (data-sharing needs
     PREALLOCATED or PREALLOCATED_WITH_REALLOC), writer always RELIABLE.
     Participant: Fast DDS default transports (UDPv4 + SHM; same-host user data goes over SHM). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="pp_participant">
      <rtps><name>lps_bench_pingpong</name></rtps>
    </participant>
    <!-- ds_auto_rel: data-sharing AUTO, reliable writer and reader -->
    <data_writer profile_name="ds_auto_rel_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>AUTOMATIC</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="ds_auto_rel_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>AUTOMATIC</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- ds_off_rel: data-sharing OFF (shared-memory transport), reliable writer and reader -->
    <data_writer profile_name="ds_off_rel_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>OFF</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="ds_off_rel_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>OFF</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- ds_auto_be: data-sharing AUTO, reliable writer, best-effort reader -->
    <data_writer profile_name="ds_auto_be_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>AUTOMATIC</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="ds_auto_be_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>BEST_EFFORT</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>AUTOMATIC</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- ds_off_be: data-sharing OFF, reliable writer, best-effort reader -->
    <data_writer profile_name="ds_off_be_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>OFF</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="ds_off_be_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>BEST_EFFORT</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>OFF</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
    <!-- ds_on_rel: data-sharing ON (creation fails for keyed types), reliable writer and reader -->
    <data_writer profile_name="ds_on_rel_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>ON</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="ds_on_rel_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos><resourceLimitsQos><max_samples>16</max_samples><max_instances>4</max_instances><max_samples_per_instance>4</max_samples_per_instance><allocated_samples>16</allocated_samples><extra_samples>4</extra_samples></resourceLimitsQos></topic>
      <qos><reliability><kind>RELIABLE</kind></reliability><durability><kind>VOLATILE</kind></durability><data_sharing><kind>ON</kind></data_sharing></qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
