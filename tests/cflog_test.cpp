// Crazyflie uSD event log reader (lps::cflog): logs written by a small writer
// here, hostile inputs, and grouping of sweep angles into revolutions.
#include <lps/cflog.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <vector>

namespace lps::cflog {
namespace {

constexpr uint16_t kMarkerId = 0, kAngleId = 1, kUartId = 2, kBeamId = 3, kFixedId = 0xFFFF;

struct TypeSpec {
  uint16_t id;
  std::string name;
  std::vector<std::string> fields;  // "name(T)"
};

const std::vector<std::string> kFixedFields = {"lighthouse.delta(f)", "stateEstimate.x(f)", "stateEstimate.y(f)",
                                               "stateEstimate.z(f)", "gyro.x(f)",           "gyro.y(f)",
                                               "gyro.z(f)",          "acc.x(f)",            "acc.y(f)",
                                               "acc.z(f)"};

// The event types of the Lighthouse recordings, with the same ids.
std::vector<TypeSpec> DefaultTypes() {
  return {{kFixedId, "fixedFrequency", kFixedFields},
          {kMarkerId, "activeMarkerModeChanged", {"mode(B)"}},
          {kAngleId, "lhAngle", {"sensor(B)", "basestation(B)", "sweep(B)", "angle(f)", "correctedAngle(f)"}},
          {kBeamId, "lhCrossingBeam", {"x(f)", "y(f)", "z(f)", "delta(f)"}},
          {kUartId, "lhUartFrame",
           {"sensor(B)", "basestation(B)", "offset(I)", "timestampFPGA(I)", "timestamp2FPGA(I)"}}};
}

// Writes a version-2 log: header, events, CRC-32. Remembers where each event
// ends and which type it is, for the tests that cut or corrupt the data.
class LogWriter {
 public:
  explicit LogWriter(const std::vector<TypeSpec>& types = DefaultTypes(), uint16_t version = 2,
                     uint8_t magic = 0xBC) {
    bytes_.push_back(magic);
    U16(version);
    U16(static_cast<uint16_t>(types.size()));
    for (const TypeSpec& t : types) {
      U16(t.id);
      Str(t.name);
      U16(static_cast<uint16_t>(t.fields.size()));
      for (const std::string& f : t.fields) Str(f);
    }
    header_size_ = bytes_.size();
  }

  void Angle(uint64_t t, uint8_t sensor, uint8_t bs, uint8_t sweep, float angle, float corrected) {
    Begin(kAngleId, t);
    U8(sensor);
    U8(bs);
    U8(sweep);
    F(angle);
    F(corrected);
    End(kAngleId);
  }
  void Fixed(uint64_t t, const std::vector<float>& values) {
    Begin(kFixedId, t);
    for (float v : values) F(v);
    End(kFixedId);
  }
  void Beam(uint64_t t, float x, float y, float z, float delta) {
    Begin(kBeamId, t);
    F(x);
    F(y);
    F(z);
    F(delta);
    End(kBeamId);
  }
  void Marker(uint64_t t, uint8_t mode) {
    Begin(kMarkerId, t);
    U8(mode);
    End(kMarkerId);
  }
  void Uart(uint64_t t, uint8_t sensor, uint8_t bs, uint32_t offset, uint32_t ts1, uint32_t ts2) {
    Begin(kUartId, t);
    U8(sensor);
    U8(bs);
    U32(offset);
    U32(ts1);
    U32(ts2);
    End(kUartId);
  }
  // An event of any id with a raw payload.
  void Raw(uint16_t id, uint64_t t, const std::vector<uint8_t>& payload) {
    Begin(id, t);
    bytes_.insert(bytes_.end(), payload.begin(), payload.end());
    End(id);
  }

  // The log with its CRC-32 appended.
  std::vector<uint8_t> Bytes() const {
    std::vector<uint8_t> out = bytes_;
    const uint32_t crc = Crc32(out.data(), out.size());
    for (int k = 0; k < 4; ++k) out.push_back(static_cast<uint8_t>(crc >> (8 * k)));
    return out;
  }
  size_t header_size() const { return header_size_; }
  const std::vector<size_t>& event_begins() const { return begins_; }
  const std::vector<size_t>& event_ends() const { return ends_; }
  const std::vector<uint16_t>& event_ids() const { return ids_; }

 private:
  void Begin(uint16_t id, uint64_t t) {
    begins_.push_back(bytes_.size());
    U16(id);
    U64(t);
  }
  void End(uint16_t id) {
    ends_.push_back(bytes_.size());
    ids_.push_back(id);
  }
  void U8(uint8_t v) { bytes_.push_back(v); }
  void U16(uint16_t v) {
    for (int k = 0; k < 2; ++k) bytes_.push_back(static_cast<uint8_t>(v >> (8 * k)));
  }
  void U32(uint32_t v) {
    for (int k = 0; k < 4; ++k) bytes_.push_back(static_cast<uint8_t>(v >> (8 * k)));
  }
  void U64(uint64_t v) {
    for (int k = 0; k < 8; ++k) bytes_.push_back(static_cast<uint8_t>(v >> (8 * k)));
  }
  void F(float v) {
    uint32_t u;
    std::memcpy(&u, &v, 4);
    U32(u);
  }
  void Str(const std::string& s) {
    bytes_.insert(bytes_.end(), s.begin(), s.end());
    bytes_.push_back(0);
  }

  std::vector<uint8_t> bytes_;
  size_t header_size_ = 0;
  std::vector<size_t> begins_, ends_;
  std::vector<uint16_t> ids_;
};

// Parses a copy of exactly `n` bytes (so that a read past the end is a read
// past the allocation, visible to the sanitizers).
bool Parse(const std::vector<uint8_t>& bytes, size_t n, Log* log, ReadSummary* s) {
  std::vector<uint8_t> copy(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(n));
  return ParseLog(copy.data(), copy.size(), "log.bin", log, s);
}
bool Parse(const std::vector<uint8_t>& bytes, Log* log, ReadSummary* s) { return Parse(bytes, bytes.size(), log, s); }

bool Same(const LhAngle& a, const LhAngle& b) {
  return a.t_us == b.t_us && a.sensor == b.sensor && a.basestation == b.basestation && a.sweep == b.sweep &&
         a.angle == b.angle && a.corrected == b.corrected;
}

// Expects the first counts of each of `got`'s vectors to equal `full`'s.
void ExpectPrefix(const Log& got, const Log& full, size_t angles, size_t fixed, size_t beams, size_t markers) {
  ASSERT_EQ(got.angles.size(), angles);
  for (size_t i = 0; i < angles; ++i) EXPECT_TRUE(Same(got.angles[i], full.angles[i])) << i;
  ASSERT_EQ(got.imu.size(), fixed);
  ASSERT_EQ(got.state_estimate.size(), fixed);
  for (size_t i = 0; i < fixed; ++i) {
    EXPECT_EQ(got.imu[i].t_us, full.imu[i].t_us);
    EXPECT_EQ(got.imu[i].gyro_rad_s, full.imu[i].gyro_rad_s);
    EXPECT_EQ(got.imu[i].acc_m_s2, full.imu[i].acc_m_s2);
    EXPECT_EQ(got.state_estimate[i].p, full.state_estimate[i].p);
  }
  ASSERT_EQ(got.crossing_beam.size(), beams);
  for (size_t i = 0; i < beams; ++i) EXPECT_EQ(got.crossing_beam[i].p, full.crossing_beam[i].p);
  ASSERT_EQ(got.markers.size(), markers);
  for (size_t i = 0; i < markers; ++i) EXPECT_EQ(got.markers[i].mode, full.markers[i].mode);
}

// A small log with every event type, fixed seed.
LogWriter SmallLog() {
  LogWriter w;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(-1, 1);
  uint64_t t = 1000;
  w.Marker(t, 1);
  for (int rev = 0; rev < 2; ++rev) {
    for (uint8_t s = 0; s < 4; ++s)
      for (uint8_t sw = 0; sw < 2; ++sw) w.Angle(t += 9, s, static_cast<uint8_t>(rev), sw, u(rng), u(rng));
    w.Uart(t += 5, 1, 0, 1234, 0xDEADBEEF, 77);
    std::vector<float> ff;
    for (int k = 0; k < 10; ++k) ff.push_back(u(rng));
    w.Fixed(t += 100, ff);
    w.Beam(t += 10, u(rng), u(rng), u(rng), u(rng));
  }
  w.Marker(t += 50, 0);
  return w;
}

// Counts of the decoded kinds among the first `n` events.
void CountKinds(const LogWriter& w, size_t n, size_t* angles, size_t* fixed, size_t* beams, size_t* markers) {
  *angles = *fixed = *beams = *markers = 0;
  for (size_t i = 0; i < n; ++i) {
    const uint16_t id = w.event_ids()[i];
    *angles += id == kAngleId;
    *fixed += id == kFixedId;
    *beams += id == kBeamId;
    *markers += id == kMarkerId;
  }
}

TEST(CfLogCrc, MatchesZlib) {
  const std::string check = "123456789";
  const auto* p = reinterpret_cast<const uint8_t*>(check.data());
  EXPECT_EQ(Crc32(p, check.size()), 0xCBF43926u);
  EXPECT_EQ(Crc32(p + 4, check.size() - 4, Crc32(p, 4)), 0xCBF43926u);  // chained like zlib's crc32()
  EXPECT_EQ(Crc32(p, 0), 0u);
  const std::string fox = "The quick brown fox jumps over the lazy dog";
  const auto* q = reinterpret_cast<const uint8_t*>(fox.data());
  EXPECT_EQ(Crc32(q, fox.size()), 0x414FA339u);
  for (size_t split = 0; split <= fox.size(); ++split)
    EXPECT_EQ(Crc32(q + split, fox.size() - split, Crc32(q, split)), 0x414FA339u) << split;
}

TEST(CfLog, RoundTripOfEveryEventType) {
  LogWriter w;
  w.Marker(100, 1);
  w.Angle(200, 3, 15, 1, 0.25f, -0.125f);
  w.Angle(201, 0, 0, 0, -1.5f, 1.75f);
  w.Uart(205, 2, 1, 10, 20, 30);
  w.Fixed(300, {0.5f, 1.0f, -2.0f, 3.5f, 180.0f, -90.0f, 45.0f, 1.0f, -0.5f, 0.25f});
  w.Beam(400, 0.1f, 0.2f, 0.3f, 0.004f);
  w.Marker(0xFFFFFFFFFFFFull, 0);
  const std::vector<uint8_t> bytes = w.Bytes();

  Log log;
  ReadSummary s;
  ASSERT_TRUE(Parse(bytes, &log, &s)) << s.message;
  EXPECT_TRUE(s.ok);
  EXPECT_TRUE(s.crc_ok);
  EXPECT_FALSE(s.truncated);
  EXPECT_EQ(s.message, "");
  EXPECT_EQ(s.bytes, static_cast<int64_t>(bytes.size()));
  EXPECT_EQ(s.events, 7);
  EXPECT_EQ(s.events_by_type, (std::map<std::string, int64_t>{{"activeMarkerModeChanged", 2},
                                                              {"fixedFrequency", 1},
                                                              {"lhAngle", 2},
                                                              {"lhCrossingBeam", 1},
                                                              {"lhUartFrame", 1}}));
  EXPECT_EQ(log.version, 2);

  ASSERT_EQ(log.angles.size(), 2u);
  EXPECT_TRUE(Same(log.angles[0], LhAngle{200, 3, 15, 1, 0.25f, -0.125f}));
  EXPECT_TRUE(Same(log.angles[1], LhAngle{201, 0, 0, 0, -1.5f, 1.75f}));

  ASSERT_EQ(log.imu.size(), 1u);
  EXPECT_EQ(log.imu[0].t_us, 300u);
  const double d2r = 3.14159265358979323846 / 180;
  EXPECT_NEAR(log.imu[0].gyro_rad_s.x(), 180 * d2r, 1e-12);
  EXPECT_NEAR(log.imu[0].gyro_rad_s.y(), -90 * d2r, 1e-12);
  EXPECT_NEAR(log.imu[0].gyro_rad_s.z(), 45 * d2r, 1e-12);
  EXPECT_NEAR(log.imu[0].acc_m_s2.x(), 9.80665, 1e-12);
  EXPECT_NEAR(log.imu[0].acc_m_s2.y(), -0.5 * 9.80665, 1e-12);
  EXPECT_NEAR(log.imu[0].acc_m_s2.z(), 0.25 * 9.80665, 1e-12);

  ASSERT_EQ(log.state_estimate.size(), 1u);
  EXPECT_EQ(log.state_estimate[0].t_us, 300u);
  EXPECT_EQ(log.state_estimate[0].p, Eigen::Vector3d(1.0, -2.0, 3.5));

  ASSERT_EQ(log.crossing_beam.size(), 1u);
  EXPECT_EQ(log.crossing_beam[0].t_us, 400u);
  EXPECT_EQ(log.crossing_beam[0].p, Eigen::Vector3d(0.1f, 0.2f, 0.3f));

  ASSERT_EQ(log.markers.size(), 2u);
  EXPECT_EQ(log.markers[0].t_us, 100u);
  EXPECT_EQ(log.markers[0].mode, 1);
  EXPECT_EQ(log.markers[1].t_us, 0xFFFFFFFFFFFFull);
  EXPECT_EQ(log.markers[1].mode, 0);
}

TEST(CfLog, FieldsAreFoundByNameInAnyOrder) {
  std::vector<TypeSpec> types = DefaultTypes();
  types[2].fields = {"angle(f)", "sweep(B)", "extra(H)", "correctedAngle(f)", "basestation(B)", "sensor(B)"};
  LogWriter w(types);
  std::vector<uint8_t> payload(2 * 4 + 3 * 1 + 2);
  const float angle = 0.5f, corrected = -0.75f;
  std::memcpy(&payload[0], &angle, 4);
  payload[4] = 1;    // sweep
  payload[5] = 0xAA;  // extra
  payload[6] = 0xBB;
  std::memcpy(&payload[7], &corrected, 4);
  payload[11] = 7;  // basestation
  payload[12] = 2;  // sensor
  w.Raw(kAngleId, 55, payload);
  Log log;
  ReadSummary s;
  ASSERT_TRUE(Parse(w.Bytes(), &log, &s)) << s.message;
  ASSERT_EQ(log.angles.size(), 1u);
  EXPECT_TRUE(Same(log.angles[0], LhAngle{55, 2, 7, 1, 0.5f, -0.75f}));
}

TEST(CfLog, ReadsAFileAndReportsFilesItCannotRead) {
  const std::vector<uint8_t> bytes = SmallLog().Bytes();
  const std::string path = "cflog_test_small.bin";  // in the test's working directory
  {
    std::ofstream f(path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  }
  Log log;
  ReadSummary s;
  EXPECT_TRUE(ReadLog(path, &log, &s)) << s.message;
  EXPECT_EQ(log.angles.size(), 16u);
  std::remove(path.c_str());

  EXPECT_FALSE(ReadLog("no_such_cflog_file.bin", &log, &s));
  EXPECT_EQ(s.message.rfind("no_such_cflog_file.bin: cannot open", 0), 0u) << s.message;
  EXPECT_FALSE(ReadLog(".", &log, &s));
  EXPECT_EQ(s.message, ".: not a regular file");
  EXPECT_FALSE(ParseLog(bytes.data(), bytes.size(), "x", nullptr, &s));
  EXPECT_FALSE(s.message.empty());
  EXPECT_TRUE(ParseLog(bytes.data(), bytes.size(), "x", &log, nullptr));  // the summary is optional
}

TEST(CfLog, RejectsBadMagicAndOtherVersions) {
  Log log;
  ReadSummary s;
  EXPECT_FALSE(Parse(LogWriter(DefaultTypes(), 2, 0xBD).Bytes(), &log, &s));
  EXPECT_EQ(s.message, "log.bin: offset 0: bad magic 0xbd (expected 0xbc)");
  EXPECT_FALSE(s.ok);

  LogWriter v1(DefaultTypes(), 1);
  v1.Marker(5, 1);
  EXPECT_FALSE(Parse(v1.Bytes(), &log, &s));
  EXPECT_EQ(s.message, "log.bin: offset 1: version 1 is not supported (expected 2)");
  EXPECT_EQ(log.version, 1);
  EXPECT_TRUE(log.markers.empty());

  EXPECT_FALSE(ParseLog(nullptr, 0, "empty.bin", &log, &s));
  EXPECT_EQ(s.message, "empty.bin: offset 0: file is empty");
}

TEST(CfLog, TruncatedAtEveryOffsetKeepsEveryWholeEvent) {
  const LogWriter w = SmallLog();
  const std::vector<uint8_t> bytes = w.Bytes();
  Log full;
  ReadSummary s;
  ASSERT_TRUE(Parse(bytes, &full, &s)) << s.message;

  for (size_t cut = 0; cut < bytes.size(); ++cut) {
    SCOPED_TRACE("cut at " + std::to_string(cut) + " of " + std::to_string(bytes.size()));
    Log log;
    EXPECT_FALSE(Parse(bytes, cut, &log, &s));
    EXPECT_FALSE(s.ok);
    EXPECT_TRUE(s.truncated) << s.message;
    EXPECT_FALSE(s.message.empty());
    size_t whole = 0;
    while (whole < w.event_ends().size() && w.event_ends()[whole] <= cut) ++whole;
    EXPECT_EQ(s.events, static_cast<int64_t>(whole)) << s.message;
    size_t a, f, b, m;
    CountKinds(w, whole, &a, &f, &b, &m);
    ExpectPrefix(log, full, a, f, b, m);
  }
}

TEST(CfLog, FlippedByteInTheEventsIsACrcMismatch) {
  const LogWriter w = SmallLog();
  const std::vector<uint8_t> bytes = w.Bytes();
  Log full;
  ReadSummary s;
  ASSERT_TRUE(Parse(bytes, &full, &s));

  for (size_t at = w.header_size(); at < bytes.size() - 4; ++at) {
    SCOPED_TRACE("byte " + std::to_string(at));
    std::vector<uint8_t> bad = bytes;
    bad[at] ^= 0xFF;
    Log log;
    EXPECT_FALSE(Parse(bad, &log, &s));
    EXPECT_FALSE(s.ok);
    EXPECT_FALSE(s.crc_ok);
    EXPECT_NE(s.message.find("CRC-32 mismatch"), std::string::npos) << s.message;
    // Every event before the one holding the flipped byte is kept.
    size_t before = 0;
    while (w.event_ends()[before] <= at) ++before;
    EXPECT_GE(s.events, static_cast<int64_t>(before));
    size_t a, f, b, m;
    CountKinds(w, before, &a, &f, &b, &m);
    Log prefix = log;
    prefix.angles.resize(std::min(prefix.angles.size(), a));
    prefix.imu.resize(std::min(prefix.imu.size(), f));
    prefix.state_estimate.resize(std::min(prefix.state_estimate.size(), f));
    prefix.crossing_beam.resize(std::min(prefix.crossing_beam.size(), b));
    prefix.markers.resize(std::min(prefix.markers.size(), m));
    ExpectPrefix(prefix, full, a, f, b, m);
  }
}

TEST(CfLog, CorruptCrcKeepsEveryEvent) {
  std::vector<uint8_t> bytes = SmallLog().Bytes();
  for (size_t k = bytes.size() - 4; k < bytes.size(); ++k) bytes[k] ^= 0xFF;
  Log log;
  ReadSummary s;
  EXPECT_FALSE(Parse(bytes, &log, &s));
  EXPECT_FALSE(s.crc_ok);
  EXPECT_FALSE(s.truncated) << s.message;
  EXPECT_EQ(s.events, 24);
  EXPECT_EQ(log.angles.size(), 16u);
  EXPECT_EQ(s.message.rfind("log.bin: offset " + std::to_string(bytes.size() - 4) + ": CRC-32 mismatch (stored 0x", 0),
            0u)
      << s.message;
}

TEST(CfLog, UnknownEventIdStopsReadingAndKeepsWhatCameBefore) {
  LogWriter w;
  w.Angle(10, 0, 0, 0, 0.1f, 0.2f);
  w.Marker(11, 1);
  w.Raw(17, 12, {1, 2, 3});
  w.Angle(13, 1, 0, 0, 0.3f, 0.4f);
  Log log;
  ReadSummary s;
  EXPECT_FALSE(Parse(w.Bytes(), &log, &s));
  EXPECT_TRUE(s.crc_ok);
  EXPECT_FALSE(s.ok);
  EXPECT_FALSE(s.truncated);
  EXPECT_EQ(s.events, 2);
  EXPECT_EQ(log.angles.size(), 1u);
  EXPECT_EQ(log.markers.size(), 1u);
  EXPECT_EQ(s.message,
            "log.bin: offset " + std::to_string(w.event_begins()[2]) + ": event of unknown type id 17");
}

TEST(CfLog, WrongFieldTypeNamesTheFieldAndTheType) {
  std::vector<TypeSpec> types = DefaultTypes();
  types[2].fields[3] = "angle(H)";
  LogWriter w(types);
  w.Raw(kAngleId, 1, std::vector<uint8_t>(9, 0));
  const std::vector<uint8_t> bytes = w.Bytes();
  Log log;
  ReadSummary s;
  EXPECT_FALSE(Parse(bytes, &log, &s));
  const std::string spec = "angle(H)";
  const auto at = std::search(bytes.begin(), bytes.end(), spec.begin(), spec.end()) - bytes.begin();
  EXPECT_EQ(s.message, "log.bin: offset " + std::to_string(at) + ": lhAngle: field 'angle' has type 'H', expected 'f'");
  EXPECT_TRUE(log.angles.empty());

  types = DefaultTypes();
  types[3].fields = {"x(f)", "y(f)"};
  EXPECT_FALSE(Parse(LogWriter(types).Bytes(), &log, &s));
  EXPECT_NE(s.message.find("lhCrossingBeam: no field 'z'"), std::string::npos) << s.message;

  types = DefaultTypes();
  types[1].fields = {"mode(B)", "mode(B)"};
  EXPECT_FALSE(Parse(LogWriter(types).Bytes(), &log, &s));
  EXPECT_NE(s.message.find("activeMarkerModeChanged: field 'mode' declared twice"), std::string::npos)
      << s.message;

  types = DefaultTypes();
  types[0].fields[4] = "gyro.x(d)";
  EXPECT_FALSE(Parse(LogWriter(types).Bytes(), &log, &s));
  EXPECT_NE(s.message.find("fixedFrequency: field 'gyro.x' has type 'd', expected 'f'"), std::string::npos)
      << s.message;
}

TEST(CfLog, FixedFrequencyReadsTheFieldsItHas) {
  std::vector<TypeSpec> types = DefaultTypes();
  types[0].fields = {"lighthouse.delta(f)", "stateEstimate.x(f)", "stateEstimate.y(f)", "stateEstimate.z(f)",
                     "acc.x(f)",            "acc.y(f)",           "acc.z(f)",           "pm.vbat(H)"};
  LogWriter w(types);
  std::vector<uint8_t> payload(7 * 4 + 2, 0);
  const float z = 1.25f;
  std::memcpy(&payload[12], &z, 4);
  w.Raw(kFixedId, 10, payload);
  Log log;
  ReadSummary s;
  ASSERT_TRUE(Parse(w.Bytes(), &log, &s)) << s.message;
  EXPECT_TRUE(log.imu.empty());  // no gyro fields
  ASSERT_EQ(log.state_estimate.size(), 1u);
  EXPECT_EQ(log.state_estimate[0].p, Eigen::Vector3d(0, 0, 1.25));
  EXPECT_EQ(s.events_by_type.at("fixedFrequency"), 1);

  types[0].fields = {"gyro.x(f)", "gyro.y(f)", "gyro.z(f)", "acc.x(f)", "acc.y(f)", "acc.z(f)", "stateEstimate.x(f)"};
  LogWriter w2(types);
  w2.Raw(kFixedId, 10, std::vector<uint8_t>(7 * 4, 0));
  ASSERT_TRUE(Parse(w2.Bytes(), &log, &s)) << s.message;
  EXPECT_EQ(log.imu.size(), 1u);
  EXPECT_TRUE(log.state_estimate.empty());  // only stateEstimate.x
}

TEST(CfLog, OtherTypesAreSkippedBySizeUnlessTheirSizeIsUnknown) {
  std::vector<TypeSpec> types = DefaultTypes();
  types.push_back({9, "wide", {"a(d)", "b(Q)", "c(q)", "d(i)", "e(h)", "f(b)"}});
  types.push_back({10, "half", {"h(e)"}});
  LogWriter w(types);
  w.Raw(9, 1, std::vector<uint8_t>(8 + 8 + 8 + 4 + 2 + 1, 0xEE));
  w.Angle(2, 0, 0, 0, 1, 1);
  w.Raw(10, 3, {0, 0});
  w.Angle(4, 0, 0, 1, 1, 1);
  Log log;
  ReadSummary s;
  EXPECT_FALSE(Parse(w.Bytes(), &log, &s));
  EXPECT_TRUE(s.crc_ok);
  EXPECT_EQ(s.events, 2);
  EXPECT_EQ(s.events_by_type.at("wide"), 1);
  EXPECT_EQ(log.angles.size(), 1u);
  EXPECT_NE(s.message.find("event of type 'half' cannot be skipped: field 'h' has unsupported type 'e'"),
            std::string::npos)
      << s.message;
}

TEST(CfLog, MalformedHeaders) {
  Log log;
  ReadSummary s;
  // A type count far beyond the types declared: the events are not a header.
  std::vector<uint8_t> bytes = SmallLog().Bytes();
  bytes[3] = 0xFF;
  bytes[4] = 0xFF;
  EXPECT_FALSE(Parse(bytes, &log, &s));
  EXPECT_FALSE(s.message.empty());
  EXPECT_TRUE(log.angles.empty());

  // The same with nothing after the declared types.
  std::vector<uint8_t> header(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(SmallLog().header_size()));
  EXPECT_FALSE(Parse(header, &log, &s));
  EXPECT_TRUE(s.truncated);
  EXPECT_NE(s.message.find("header ends inside the id of event type 6 of 65535"), std::string::npos) << s.message;

  // A name without its NUL running to the end of the file.
  std::vector<uint8_t> no_nul = {0xBC, 2, 0, 1, 0, 1, 0, 'l', 'h', 'A', 'n', 'g', 'l', 'e'};
  EXPECT_FALSE(Parse(no_nul, &log, &s));
  EXPECT_TRUE(s.truncated);
  EXPECT_EQ(s.message, "log.bin: offset 7: header ends inside the name of event type 1 of 1 (no NUL before the end)");

  // A name without its NUL running into the field count.
  std::vector<uint8_t> into = {0xBC, 2, 0, 1, 0, 1, 0, 'l', 'h', 1, 0, 'm', '(', 'B', ')', 0};
  EXPECT_FALSE(Parse(into, &log, &s));
  EXPECT_EQ(s.message, "log.bin: offset 7: the name of event type 1 of 1 is not printable text (a missing NUL?)");

  // A field name without its NUL, an empty name, a field not of the form name(T).
  std::vector<uint8_t> field = {0xBC, 2, 0, 1, 0, 1, 0, 'a', 0, 1, 0, 'm', '(', 'B', ')'};
  EXPECT_FALSE(Parse(field, &log, &s));
  EXPECT_TRUE(s.truncated);
  std::vector<uint8_t> empty = {0xBC, 2, 0, 1, 0, 1, 0, 0, 0, 0};
  EXPECT_FALSE(Parse(empty, &log, &s));
  EXPECT_EQ(s.message, "log.bin: offset 7: the name of event type 1 of 1 is empty");
  std::vector<uint8_t> form = {0xBC, 2, 0, 1, 0, 1, 0, 'a', 0, 1, 0, 'm', 'B', 0};
  EXPECT_FALSE(Parse(form, &log, &s));
  EXPECT_EQ(s.message, "log.bin: offset 11: a: field 'mB' is not of the form name(T)");

  // Two types with one id, or one name.
  std::vector<TypeSpec> types = DefaultTypes();
  types[4].id = kAngleId;
  EXPECT_FALSE(Parse(LogWriter(types).Bytes(), &log, &s));
  EXPECT_NE(s.message.find("event type id 1 declared twice ('lhAngle', 'lhUartFrame')"), std::string::npos)
      << s.message;
  types = DefaultTypes();
  types[4].name = "lhAngle";
  EXPECT_FALSE(Parse(LogWriter(types).Bytes(), &log, &s));
  EXPECT_NE(s.message.find("event type 'lhAngle' declared twice"), std::string::npos) << s.message;
}

TEST(CfLog, RandomCorruptionIsReportedNeverFatal) {
  const std::vector<uint8_t> bytes = SmallLog().Bytes();
  std::mt19937 rng(11);
  for (int trial = 0; trial < 3000; ++trial) {
    std::vector<uint8_t> bad = bytes;
    const int changes = 1 + static_cast<int>(rng() % 8);
    for (int k = 0; k < changes; ++k) bad[rng() % bad.size()] = static_cast<uint8_t>(rng());
    if (rng() % 2) bad.resize(rng() % bad.size());
    Log log;
    ReadSummary s;
    const bool ok = Parse(bad, &log, &s);
    EXPECT_EQ(ok, s.ok);
    EXPECT_EQ(ok, s.message.empty()) << s.message;
    int64_t by_type = 0;
    for (const auto& [name, n] : s.events_by_type) by_type += n;
    EXPECT_EQ(by_type, s.events);
    EXPECT_LE(static_cast<int64_t>(log.angles.size() + log.imu.size() + log.crossing_beam.size() + log.markers.size()),
              s.events);
  }
}


// ---------------------------------------------------------------------------
// GroupRevolutions

struct AngleGen {
  std::vector<LhAngle> angles;
  void Add(uint64_t t, int bs, int sensor, int sweep, float a) {
    angles.push_back({t, static_cast<uint8_t>(sensor), static_cast<uint8_t>(bs), static_cast<uint8_t>(sweep), a,
                      a + 0.01f});
  }
  // A full burst of station `bs` from t, 9 us apart; values from `seed`.
  void Burst(uint64_t t, int bs, unsigned seed) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<float> u(-1, 1);
    for (int s = 0; s < 4; ++s)
      for (int m = 0; m < 2; ++m) Add(t + 9 * static_cast<uint64_t>(2 * s + m), bs, s, m, u(rng));
  }
};

void ExpectFull(const Revolution& r) {
  for (int s = 0; s < 4; ++s) EXPECT_EQ(r.mask[s], 3) << "sensor " << s;
}

TEST(CfLogGroup, InterleavedStationsAreGroupedPerStation) {
  AngleGen g;
  // As in the recordings: (time_us station sensor sweep).
  const int rows[][4] = {{52219745, 0, 0, 0}, {52219791, 0, 0, 1}, {52219800, 1, 0, 0}, {52219846, 1, 0, 1},
                         {52219854, 0, 1, 0}, {52219863, 0, 1, 1}, {52219872, 1, 1, 0}, {52219881, 1, 1, 1},
                         {52219890, 0, 2, 0}, {52219899, 0, 2, 1}, {52219908, 1, 2, 0}, {52219917, 1, 2, 1},
                         {52219926, 0, 3, 0}, {52219935, 0, 3, 1}, {52219944, 1, 3, 0}, {52219953, 1, 3, 1}};
  for (const auto& r : rows)
    g.Add(static_cast<uint64_t>(r[0]), r[1], r[2], r[3], static_cast<float>(r[1] * 10 + r[2] * 2 + r[3]) * 0.01f);
  g.Burst(52239745, 0, 5);  // the next revolutions, 20 ms on
  g.Burst(52239800, 1, 6);
  GroupSummary gs;
  const std::vector<Revolution> revs = GroupRevolutions(g.angles, &gs);
  ASSERT_EQ(revs.size(), 4u);
  EXPECT_EQ(gs.revolutions, 4);
  EXPECT_EQ(gs.repeats_dropped, 0);
  EXPECT_EQ(gs.incomplete, 0);
  EXPECT_EQ(gs.duplicate_hits, 0);
  EXPECT_EQ(revs[0].t_us, 52219745u);
  EXPECT_EQ(revs[0].basestation, 0);
  EXPECT_EQ(revs[1].t_us, 52219800u);
  EXPECT_EQ(revs[1].basestation, 1);
  EXPECT_EQ(revs[2].basestation, 0);
  EXPECT_EQ(revs[3].basestation, 1);
  for (const Revolution& r : revs) ExpectFull(r);
  for (int bs = 0; bs < 2; ++bs)
    for (int s = 0; s < 4; ++s)
      for (int m = 0; m < 2; ++m) {
        const float want = static_cast<float>(bs * 10 + s * 2 + m) * 0.01f;
        EXPECT_EQ(revs[static_cast<size_t>(bs)].angle[s][m], want);
        EXPECT_EQ(revs[static_cast<size_t>(bs)].corrected[s][m], want + 0.01f);
      }
}

TEST(CfLogGroup, RepeatedBlockIsDroppedAndAGenuineIdenticalOneKept) {
  AngleGen g;
  g.Burst(1000000, 0, 1);
  g.Burst(1000300, 1, 2);
  // Station 0's revolution logged again 12.3 ms later, interleaved with station 1.
  AngleGen rep;
  rep.Burst(1012300, 0, 1);
  AngleGen s1;
  s1.Burst(1012310, 1, 3);
  for (size_t i = 0; i < 8; ++i) {
    g.angles.push_back(rep.angles[i]);
    g.angles.push_back(s1.angles[i]);
  }
  // A genuine revolution with the same values 20 ms after the first: kept.
  g.Burst(1020000, 0, 1);
  // And one identical but for a single bit: not a repeat.
  g.Burst(1030000, 0, 1);
  g.angles.back().corrected = std::nextafter(g.angles.back().corrected, 2.0f);

  GroupSummary gs;
  const std::vector<Revolution> revs = GroupRevolutions(g.angles, &gs);
  EXPECT_EQ(gs.repeats_dropped, 1);
  ASSERT_EQ(revs.size(), 5u);
  EXPECT_EQ(gs.revolutions, 5);
  const uint64_t want_t[] = {1000000, 1000300, 1012310, 1020000, 1030000};
  const int want_bs[] = {0, 1, 1, 0, 0};
  for (size_t i = 0; i < revs.size(); ++i) {
    EXPECT_EQ(revs[i].t_us, want_t[i]) << i;
    EXPECT_EQ(revs[i].basestation, want_bs[i]) << i;
    ExpectFull(revs[i]);
  }
  EXPECT_EQ(std::memcmp(revs[0].angle, revs[3].angle, sizeof revs[0].angle), 0);

  // A repeat window shorter than the 12.3 ms keeps the repeat.
  EXPECT_EQ(GroupRevolutions(g.angles, &gs, 3000, 5000).size(), 6u);
  EXPECT_EQ(gs.repeats_dropped, 0);
}

TEST(CfLogGroup, IncompleteBurstShowsWhatIsMissing) {
  AngleGen g;
  g.Burst(5000, 2, 4);
  g.angles.erase(g.angles.begin() + 5);  // sensor 2, sweep 1
  g.angles.erase(g.angles.begin() + 0);  // sensor 0, sweep 0
  GroupSummary gs;
  const std::vector<Revolution> revs = GroupRevolutions(g.angles, &gs);
  ASSERT_EQ(revs.size(), 1u);
  EXPECT_EQ(gs.incomplete, 1);
  EXPECT_EQ(revs[0].basestation, 2);
  EXPECT_EQ(revs[0].t_us, 5009u);
  EXPECT_EQ(revs[0].mask[0], 2);
  EXPECT_EQ(revs[0].mask[1], 3);
  EXPECT_EQ(revs[0].mask[2], 1);
  EXPECT_EQ(revs[0].mask[3], 3);
  EXPECT_EQ(revs[0].angle[0][0], 0.0f);
}

TEST(CfLogGroup, DuplicateHitStartsANewBurst) {
  AngleGen g;
  g.Add(100, 0, 0, 0, 0.1f);
  g.Add(110, 0, 0, 1, 0.2f);
  g.Add(120, 0, 0, 0, 0.3f);  // (sensor 0, sweep 0) again
  g.Add(130, 0, 1, 0, 0.4f);
  GroupSummary gs;
  const std::vector<Revolution> revs = GroupRevolutions(g.angles, &gs);
  EXPECT_EQ(gs.duplicate_hits, 1);
  ASSERT_EQ(revs.size(), 2u);
  EXPECT_EQ(revs[0].t_us, 100u);
  EXPECT_EQ(revs[0].mask[0], 3);
  EXPECT_EQ(revs[0].mask[1], 0);
  EXPECT_EQ(revs[1].t_us, 120u);
  EXPECT_EQ(revs[1].mask[0], 1);
  EXPECT_EQ(revs[1].mask[1], 1);
  EXPECT_EQ(revs[1].angle[0][0], 0.3f);
  EXPECT_EQ(gs.incomplete, 2);
}

TEST(CfLogGroup, GapsSplitBurstsAndBadIndicesAreSkipped) {
  AngleGen g;
  g.Add(1000, 3, 0, 0, 0.1f);
  g.Add(3999, 3, 0, 1, 0.2f);  // 2999 us later: same burst
  g.Add(7000, 3, 1, 0, 0.3f);  // 3001 us later: a new one
  g.Add(7001, 3, 4, 0, 0.5f);  // no sensor 4
  g.Add(7002, 3, 1, 2, 0.5f);  // no sweep 2
  g.Add(7003, 200, 1, 1, 0.5f);  // any station number is grouped
  GroupSummary gs;
  const std::vector<Revolution> revs = GroupRevolutions(g.angles, &gs);
  ASSERT_EQ(revs.size(), 3u);
  EXPECT_EQ(gs.invalid, 2);
  EXPECT_EQ(revs[0].mask[0], 3);
  EXPECT_EQ(revs[1].t_us, 7000u);
  EXPECT_EQ(revs[2].basestation, 200);
  EXPECT_TRUE(GroupRevolutions({}, nullptr).empty());
}

}  // namespace
}  // namespace lps::cflog
