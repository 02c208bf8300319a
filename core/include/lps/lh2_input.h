// From a Crazyflie log to the body tracker's input: each base-station
// revolution of lhAngle events becomes an AngleRevolution of the body with
// every hit at its own instant (Lh2HitTime), the fixedFrequency gyro and
// accelerometer samples become ImuSamples; all on the log's clock in seconds.
#pragma once

#include <lps/body_tracker.h>
#include <lps/cflog.h>
#include <lps/site.h>

#include <cstdint>
#include <vector>

namespace lps {

struct Lh2Input {
  std::vector<AngleRevolution> revolutions;  // in order of their reference instant
  std::vector<ImuSample> imu;               // in time order
  int64_t unknown_transmitter = 0;           // revolutions of a station not in the site (skipped)
  int64_t hits = 0;
  int64_t sensors_outside_body = 0;          // hits of a sensor index the body does not have (skipped)
  cflog::GroupSummary groups;
};

// The body's input from a log. `use_corrected`: the firmware's corrected
// angles instead of the raw ones (then the site's transmitters should set
// use_factory_terms: false).
Lh2Input Lh2InputFromLog(const cflog::Log& log, const SiteConfig& site, const Body& body, bool use_corrected = false);

// One event stream in time order: revolutions and IMU samples interleaved
// by time, fed to the tracker; one estimate per revolution.
std::vector<BodyEstimate> TrackBody(const Lh2Input& in, const SiteConfig& site, const Body& body,
                                    BodyTrackerStats* stats = nullptr);

}  // namespace lps
