#!/usr/bin/env python3
"""Writes the Fast DDS 2.9 XML profile variants used by the end-to-end
benchmark (bench/README.md). Every variant defines the profile names lps_node
uses (config/lps_qos.xml) with the same reliability, history, deadline and
liveliness, plus resource limits for up to 2048 transmitters (instances) per
keyed topic (Fast DDS defaults to max_instances = 10) and the shipped
participant discovery settings (DISCOVERY below); each variant changes one
Fast DDS setting:

  baseline.xml        node semantics (config/lps_qos.xml: RELIABLE writers,
                      BEST_EFFORT timing and pose readers, a deadline offered
                      by the pose writer only), Fast DDS defaults
                      otherwise (SHM + UDPv4 transports, data-sharing AUTO,
                      synchronous publishing)
  udp.xml             UDPv4 transport only (no shared memory)
  shm.xml             shared-memory transport only
  datasharing_off.xml data-sharing delivery disabled
  async.xml           asynchronous publishing (writers' publishMode)
  best_effort.xml     BEST_EFFORT timing and pose writers too (a BEST_EFFORT
                      writer does not match RELIABLE, ROS-2-default, readers)
  no_deadline.xml     no deadline QoS at all, not even the pose writer's offered
                      one (subscribers requesting a deadline do not match: not
                      the shipped semantics)
  dds_deadlines.xml   DDS deadlines on the timing writer and reader and the pose
                      reader as well (LPS's shipped profile until 2026-12-14;
                      the node now checks the timing deadline itself)
  no_liveliness.xml   no liveliness QoS (Fast DDS default: AUTOMATIC, infinite lease)
  reliable_readers.xml RELIABLE timing and pose readers (LPS's shipped profile
                      until 2026-12-14; be_readers.xml in older results is
                      today's baseline)
  no_limits.xml       no resource limits (Fast DDS default max_instances = 10:
                      fine for one transmitter, loses the 11th)

Run from this directory: python3 make_profiles.py
"""

# The shipped participant discovery settings (config/lps_qos.xml, bench/e2e/RESTART.md), in every variant.
DISCOVERY = ("<builtin><discovery_config>"
             "<leaseDuration><sec>2</sec><nanosec>0</nanosec></leaseDuration>"
             "<leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>"
             "<initialAnnouncements><count>10</count><period><sec>0</sec><nanosec>20000000</nanosec></period></initialAnnouncements>"
             "</discovery_config></builtin>")

DL50 = "<deadline><period><sec>0</sec><nanosec>50000000</nanosec></period></deadline>"
DL100 = "<deadline><period><sec>0</sec><nanosec>100000000</nanosec></period></deadline>"


def liveliness(lease_s, announce_ns=None):
    a = (f"<announcement_period><sec>0</sec><nanosec>{announce_ns}</nanosec></announcement_period>"
         if announce_ns else "")
    return (f"<liveliness><kind>AUTOMATIC</kind><lease_duration><sec>{lease_s}</sec><nanosec>0</nanosec>"
            f"</lease_duration>{a}</liveliness>")


MAX_INSTANCES = 2048  # transmitters per keyed topic (lps_node kMaxTransmitters); Fast DDS's default of 10 loses the 11th transmitter on


def endpoint(kind, name, depth, rel, extra, durability="VOLATILE", keyed=True):
    keyed = keyed and LIMITS
    rl = (f"<resourceLimitsQos><max_samples>{MAX_INSTANCES * depth}</max_samples>"
          f"<max_instances>{MAX_INSTANCES}</max_instances><max_samples_per_instance>{depth}"
          f"</max_samples_per_instance><allocated_samples>{min(MAX_INSTANCES * depth, 1024)}</allocated_samples>"
          f"</resourceLimitsQos>") if keyed else ""
    return f"""    <{kind} profile_name="{name}">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>{depth}</depth></historyQos>{rl}</topic>
      <qos>
        <reliability><kind>{rel}</kind></reliability>
        <durability><kind>{durability}</kind></durability>
        {extra}
      </qos>
    </{kind}>
"""


LIMITS = True


def profile(transport=None, data_sharing=None, publish_mode=None, reliability="RELIABLE",
            live=True, limits=True, reader_reliability="BEST_EFFORT", deadline_where="pose_writer"):
    global LIMITS
    LIMITS = limits
    # deadline_where: "pose_writer" (shipped), "all" (DDS deadlines on the timing
    # writer and reader and the pose reader too), "none"
    dl50, dl100 = (DL50, DL100) if deadline_where == "all" else ("", "")
    dl_pose_writer = DL50 if deadline_where in ("all", "pose_writer") else ""
    lv = liveliness if live else (lambda *a: "")
    tr_desc, part_tr = "", ""
    if transport == "udp":
        tr_desc = """    <transport_descriptors>
      <transport_descriptor><transport_id>lps_udp</transport_id><type>UDPv4</type></transport_descriptor>
    </transport_descriptors>
"""
        part_tr = "<userTransports><transport_id>lps_udp</transport_id></userTransports><useBuiltinTransports>false</useBuiltinTransports>"
    elif transport == "shm":
        tr_desc = """    <transport_descriptors>
      <transport_descriptor><transport_id>lps_shm</transport_id><type>SHM</type></transport_descriptor>
    </transport_descriptors>
"""
        part_tr = "<userTransports><transport_id>lps_shm</transport_id></userTransports><useBuiltinTransports>false</useBuiltinTransports>"
    ds = f"<data_sharing><kind>{data_sharing}</kind></data_sharing>" if data_sharing else ""
    pm = f"<publishMode><kind>{publish_mode}</kind></publishMode>" if publish_mode else ""
    w = ds + pm
    r = ds
    out = f"""<?xml version="1.0" encoding="UTF-8" ?>
<!-- Generated by bench/e2e/profiles/make_profiles.py: one Fast DDS setting varied, see bench/README.md. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
{tr_desc}    <participant profile_name="lps_participant">
      <rtps><name>lps</name>{part_tr}{DISCOVERY}</rtps>
    </participant>
"""
    out += endpoint("data_writer", "lps_timing_writer", 4, reliability, dl50 + lv(1, 250000000) + w)
    rr = "BEST_EFFORT" if reliability == "BEST_EFFORT" else reader_reliability
    out += endpoint("data_reader", "lps_timing_reader", 4, rr, dl50 + lv(2) + r)
    out += endpoint("data_writer", "lps_pose_writer", 1, reliability, dl_pose_writer + lv(1, 250000000) + w)
    out += endpoint("data_reader", "lps_pose_reader", 16, rr, dl100 + r)
    out += endpoint("data_writer", "lps_health_writer", 1, "RELIABLE", liveliness(5, 500000000) + pm, "TRANSIENT_LOCAL")
    out += endpoint("data_reader", "lps_health_reader", 4, "RELIABLE", "", "TRANSIENT_LOCAL")
    out += endpoint("data_writer", "lps_truth_writer", 64, "RELIABLE", pm)
    out += endpoint("data_reader", "lps_truth_reader", 64, "RELIABLE", "")
    out += "  </profiles>\n</dds>\n"
    return out


VARIANTS = {
    "baseline": {},
    "udp": {"transport": "udp"},
    "shm": {"transport": "shm"},
    "datasharing_off": {"data_sharing": "OFF"},
    "async": {"publish_mode": "ASYNCHRONOUS"},
    "best_effort": {"reliability": "BEST_EFFORT"},
    "no_deadline": {"deadline_where": "none"},
    "dds_deadlines": {"deadline_where": "all"},
    "no_liveliness": {"live": False},
    "no_limits": {"limits": False},
    "reliable_readers": {"reader_reliability": "RELIABLE"},
}

if __name__ == "__main__":
    for name, kw in VARIANTS.items():
        with open(f"{name}.xml", "w") as f:
            f.write(profile(**kw))
