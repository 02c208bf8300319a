// Reader for Crazyflie uSD event logs (format version 2), as written by the
// Crazyflie's uSD deck, and grouping of its Lighthouse sweep angles into
// base-station revolutions.
//
// The format (little-endian): byte 0 is the magic 0xBC, then uint16 version
// and uint16 n_event_types. Per event type: uint16 id, a NUL-terminated name,
// uint16 n_fields and per field a NUL-terminated "name(T)", T a Python struct
// code (f d B b H h I i Q q). Then events until 4 bytes before the end: uint16
// id, uint64 timestamp_us and the packed fields of that type. The last 4 bytes
// are the CRC-32 (zlib's) of everything before them.
//
// Event types decoded (fields looked up by name, extra fields are skipped):
//   lhAngle(sensor B, basestation B, sweep B, angle f, correctedAngle f)
//   fixedFrequency(stateEstimate.x/y/z f, gyro.x/y/z f [deg/s], acc.x/y/z f [g], ...)
//   lhCrossingBeam(x f, y f, z f, ...)
//   activeMarkerModeChanged(mode B)
// Every other type is skipped by its declared size and counted by name.
#pragma once

#include <Eigen/Core>

#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace lps::cflog {

// One sweep angle (rad) of one photodiode.
struct LhAngle {
  uint64_t t_us = 0;
  uint8_t sensor = 0;       // 0..3
  uint8_t basestation = 0;  // 0..15
  uint8_t sweep = 0;        // 0 or 1
  float angle = 0;          // raw
  float corrected = 0;      // the firmware's corrected angle (correctedAngle)
};

struct ImuSample {
  uint64_t t_us = 0;
  Eigen::Vector3d gyro_rad_s = Eigen::Vector3d::Zero();  // logged in deg/s
  Eigen::Vector3d acc_m_s2 = Eigen::Vector3d::Zero();    // logged in g (x 9.80665)
};

struct TimedPosition {
  uint64_t t_us = 0;
  Eigen::Vector3d p = Eigen::Vector3d::Zero();  // m
};

// Motion-capture markers switched on (mode != 0) or off (mode 0).
struct MarkerEvent {
  uint64_t t_us = 0;
  int mode = 0;
};

struct Log {
  int version = 0;
  std::vector<LhAngle> angles;                // in file order
  std::vector<ImuSample> imu;                 // fixedFrequency, when all six gyro.* and acc.* fields exist
  std::vector<TimedPosition> state_estimate;  // fixedFrequency stateEstimate.x/y/z, when all three exist
  std::vector<TimedPosition> crossing_beam;   // lhCrossingBeam
  std::vector<MarkerEvent> markers;           // activeMarkerModeChanged
};

struct ReadSummary {
  bool ok = false;         // the whole file was read and its CRC matches
  bool crc_ok = false;     // the stored CRC-32 matches the data before it
  bool truncated = false;  // the data ended inside the header or an event, or without a CRC
  int64_t events = 0;      // events read (all types)
  std::map<std::string, int64_t> events_by_type;  // every declared type, by name
  int64_t bytes = 0;                              // size of the input
  // Empty when ok; else "FILE: offset N: what", e.g.
  //   "log.bin: offset 1234: event of unknown type id 17"
  //   "log.bin: offset 201: lhAngle: field 'angle' has type 'H', expected 'f'"
  // A CRC mismatch found together with another problem is appended after "; ".
  std::string message;
};

// Reads a log file (see ParseLog). A file that cannot be opened or read gives
// false and "FILE: what".
bool ReadLog(const std::string& path, Log* log, ReadSummary* summary);

// Parses a log held in memory; `name_for_messages` starts every message.
// *log and *summary are reset first. Returns summary->ok.
//
// Returns false with nothing but the version in *log when the header is
// unusable (bad magic, version != 2, header cut short or malformed, duplicate
// type ids or names) or when a decoded event type lacks a field or has one of
// an unexpected type.
//
// Otherwise every event up to the first problem is kept: an event of an
// undeclared type id, an event of a type whose size is unknown (a field code
// outside the list above), or the data ending inside an event (`truncated`).
// When the CRC does not match, the last 4 bytes may be the start of an event
// of a log cut short before its CRC was written, so events are read up to
// the very end: a log cut anywhere keeps every event that lies wholly in it.
// Only when exactly 4 bytes remain after an event and they do not start with
// a declared type id are they taken as a corrupt CRC rather than a cut event.
bool ParseLog(const uint8_t* data, size_t size, const std::string& name_for_messages, Log* log,
              ReadSummary* summary);

// zlib's crc32(): Crc32(p, n) of a whole buffer, or chained over pieces by
// passing the previous result as `crc`. Crc32("123456789") = 0xCBF43926.
uint32_t Crc32(const uint8_t* data, size_t size, uint32_t crc = 0);

// One base station's revolution: the lhAngle events of one station logged in
// one burst (up to 4 sensors x 2 sweeps, logged within < 1 ms; events of
// another station may be interleaved with it).
struct Revolution {
  uint64_t t_us = 0;            // log time of the burst's first event
  int basestation = 0;
  uint8_t mask[4] = {0, 0, 0, 0};  // bit m set: sweep m of sensor s present
  float angle[4][2] = {};          // raw
  float corrected[4][2] = {};
};

struct GroupSummary {
  int64_t revolutions = 0;      // returned
  int64_t repeats_dropped = 0;  // bursts dropped as a repeat of the one before
  int64_t incomplete = 0;       // returned revolutions that miss a (sensor, sweep)
  int64_t duplicate_hits = 0;   // a (sensor, sweep) seen a second time in a burst
  int64_t invalid = 0;          // angles skipped: sensor > 3 or sweep > 1
};

// Groups angles into revolutions, each station on its own (one open burst per
// station). A burst is a run of events of one station, each less than
// burst_gap_us after the one before, that does not repeat a (sensor, sweep)
// already in it; a repeated (sensor, sweep) is counted in duplicate_hits and
// starts a new burst. A burst that has the same (sensor, sweep) set as the
// station's previous revolution (the last one kept), every angle and corrected
// angle bitwise equal to it, and that starts less than repeat_max_gap_us after
// it, is the same revolution logged a second time (the crossing-beam firmware
// does so for station 0): it is dropped and counted. The result is in the
// order of each burst's first event in `angles`. `summary` may be null.
std::vector<Revolution> GroupRevolutions(const std::vector<LhAngle>& angles, GroupSummary* summary,
                                         uint64_t burst_gap_us = 3000, uint64_t repeat_max_gap_us = 15000);

}  // namespace lps::cflog
