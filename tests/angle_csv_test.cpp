// The angle CSV (lps/angle_csv.h): round trip through the body tracker, and
// every malformed row reported with its line and skipped.
#include <lps/angle_csv.h>
#include <lps/lh2_sim.h>
#include <lps/site.h>

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

namespace lps {
namespace {

SiteConfig Site() { return LoadSite(std::string(LPS_SOURCE_DIR) + "/config/crazyflie_lh2.yaml"); }

std::string Write(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}

TEST(AngleCsv, RoundTripGivesTheSamePoses) {
  const SiteConfig site = Site();
  const Body& body = site.bodies[0];
  Lh2SimOptions o;
  o.duration_s = 4;
  o.sigma_rad = 1e-4;
  const Lh2Input in = SimulateLh2(site, body, CircleTrajectory(Vec3(0, 0, 1), 0.6, 1.5), o);
  std::ostringstream os;
  WriteAngleHeader(os);
  for (const auto& r : in.revolutions) WriteAngleRows(os, r);
  const std::string path = Write("angles_roundtrip.csv", os.str());
  Lh2Input back;
  CsvReadStats st;
  std::string err;
  std::vector<std::string> errors;
  ASSERT_TRUE(ReadAngleCsv(path, site, &back.revolutions, &st, [&](const std::string& m) { errors.push_back(m); }, &err)) << err;
  EXPECT_TRUE(errors.empty()) << errors.front();
  ASSERT_EQ(back.revolutions.size(), in.revolutions.size());
  for (size_t i = 0; i < in.revolutions.size(); ++i) {
    ASSERT_EQ(back.revolutions[i].transmitter, in.revolutions[i].transmitter);
    ASSERT_EQ(back.revolutions[i].hits.size(), in.revolutions[i].hits.size());
    EXPECT_NEAR(back.revolutions[i].t, in.revolutions[i].t, 1e-9);
  }
  // Without the IMU on both sides: the poses agree to what the nanosecond
  // rounding of the instants leaves.
  Lh2Input a = in;
  a.imu.clear();
  const auto ea = TrackBody(a, site, body);
  const auto eb = TrackBody(back, site, body);
  ASSERT_EQ(ea.size(), eb.size());
  int ok = 0;
  for (size_t i = 0; i < ea.size(); ++i) {
    ASSERT_EQ(ea[i].status, eb[i].status);
    if (!ea[i].has_pose) continue;
    EXPECT_LT((ea[i].pose.T - eb[i].pose.T).norm(), 1e-6);
    ok += ea[i].status == SolveStatus::OK;
  }
  EXPECT_GT(ok, 300);
}

TEST(AngleCsv, MalformedRowsAreReportedAndSkipped) {
  const SiteConfig site = Site();
  const std::string path = Write("angles_bad.csv",
                                 "t_ns,transmitter_id,sensor,sweep,angle_rad\n"
                                 "1000000,0,0,0,0.1\n"           // 2: good
                                 "1000100,0,1,0\n"               // 3: 4 fields
                                 "1000200,7,1,0,0.1\n"           // 4: unknown transmitter
                                 "1000300,0,1,2,0.1\n"           // 5: sweep 2
                                 "1000400,0,-1,0,0.1\n"          // 6: negative sensor
                                 "1000500,0,1,0,nan\n"           // 7: not finite
                                 "x,0,1,0,0.1\n"                 // 8: time not a number
                                 "900000,0,1,0,0.1\n"            // 9: back in time
                                 "\n"                            // 10: blank, ignored
                                 "1000600,0,1,0,0.1\r\n"         // 11: good (CRLF)
                                 "1000700,1,0,0,0.2\n");         // 12: good
  std::vector<AngleRevolution> revs;
  CsvReadStats st;
  std::string err;
  std::vector<std::string> errors;
  ASSERT_TRUE(ReadAngleCsv(path, site, &revs, &st, [&](const std::string& m) { errors.push_back(m); }, &err));
  EXPECT_EQ(st.rows, 10);
  EXPECT_EQ(st.skipped, 7);
  ASSERT_EQ(errors.size(), 7u);
  const char* expect[] = {":3: expected 5 fields", ":4: transmitter_id: '7' is not a transmitter", ":5: sweep: expected 0 or 1",
                          ":6: sensor: expected 0..63", ":7: angle_rad: expected a finite number", ":8: t_ns: expected an integer",
                          ":9: t_ns goes back in time for transmitter 0"};
  for (int i = 0; i < 7; ++i) EXPECT_NE(errors[i].find(std::string("angles_bad.csv") + expect[i]), std::string::npos) << errors[i];
  int hits = 0;
  for (const auto& r : revs) hits += static_cast<int>(r.hits.size());
  EXPECT_EQ(hits, 3);
  // A wrong header or a missing file is an error, not a skipped row.
  EXPECT_FALSE(ReadAngleCsv(Write("angles_hdr.csv", "t,tx\n"), site, &revs, &st, [](const std::string&) {}, &err));
  EXPECT_NE(err.find(":1: expected the header"), std::string::npos) << err;
  EXPECT_FALSE(ReadAngleCsv(::testing::TempDir() + "no_such.csv", site, &revs, &st, [](const std::string&) {}, &err));
  EXPECT_NE(err.find("cannot open"), std::string::npos);
}

TEST(AngleCsv, RevolutionsSplitOnARepeatOrAfterThreeQuartersOfAPeriod) {
  const SiteConfig site = Site();
  // Station 0, period ~20 ms: two hits 5 ms apart, the same (sensor, sweep)
  // 1 ms later (a new revolution), then a hit 16 ms after that one's start.
  const std::string path = Write("angles_split.csv",
                                 "t_ns,transmitter_id,sensor,sweep,angle_rad\n"
                                 "0,0,0,0,0.1\n"
                                 "5000000,0,0,1,0.1\n"
                                 "6000000,0,0,1,0.1\n"
                                 "22000000,0,1,0,0.1\n");
  std::vector<AngleRevolution> revs;
  CsvReadStats st;
  std::string err;
  ASSERT_TRUE(ReadAngleCsv(path, site, &revs, &st, [](const std::string&) {}, &err));
  ASSERT_EQ(revs.size(), 3u);
  EXPECT_EQ(revs[0].hits.size(), 2u);
  EXPECT_EQ(revs[1].hits.size(), 1u);
  EXPECT_EQ(revs[2].hits.size(), 1u);
}

}  // namespace
}  // namespace lps
