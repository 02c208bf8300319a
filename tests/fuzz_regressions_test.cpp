// Regression tests for what bench/fuzz found (bench/fuzz/REPORT.md), one
// test per finding fixed in this branch's files.
#include "test_util.h"

#include <lps/csv.h>
#include <lps/timing.h>

#include <fstream>
#include <string>
#include <vector>

namespace lps {
namespace {

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

// fuzz_sample found int64 overflow in TimingToAngles (t1 - t0 of wire
// values). The offline path reaches the same code with any int64 a CSV
// holds: the reader now takes hub times only in [0, 4e18] ns and reports the
// others by file, line and field.
TEST(FuzzRegressions, TimingCsvRejectsTimesOutsideTheHubRange) {
  const std::string path = WriteFile("fuzz_regr_times.csv",
                                     "transmitter_id,sweep,receiver_id,t0_ns,t1_ns,t2_ns\n"
                                     "1,0,1,1700000000000000000,1700000000010000000,1700000000020000000\n"
                                     "1,0,2,-9000000000000000000,9000000000000000000,1\n"
                                     "1,0,3,1700000000000000000,4000000000000000001,1700000000020000000\n"
                                     "1,0,4,1700000000000000000,1700000000010000000,-1\n"
                                     "1,1,5,0,0,4000000000000000000\n");
  std::vector<TimedRevolution> revs;
  CsvReadStats st;
  std::vector<std::string> errors;
  std::string err;
  ASSERT_TRUE(ReadTimingCsv(path, &revs, &st, [&](const std::string& m) { errors.push_back(m); }, &err)) << err;
  EXPECT_EQ(st.rows, 5);
  EXPECT_EQ(st.skipped, 3);
  ASSERT_EQ(errors.size(), 3u);
  EXPECT_NE(errors[0].find(path + ":3: t0_ns -9000000000000000000 out of range"), std::string::npos) << errors[0];
  EXPECT_NE(errors[1].find(":4: t1_ns 4000000000000000001 out of range"), std::string::npos) << errors[1];
  EXPECT_NE(errors[2].find(":5: t2_ns -1 out of range"), std::string::npos) << errors[2];
  // The good rows are kept, the bounds 0 and 4e18 included.
  ASSERT_EQ(revs.size(), 2u);
  ASSERT_EQ(revs[0].hits.size(), 1u);
  EXPECT_EQ(revs[0].hits[0].receiver_id, 1);
  ASSERT_EQ(revs[1].hits.size(), 1u);
  EXPECT_EQ(revs[1].hits[0].t2, 4000000000000000000LL);
  // Every kept hit converts without overflow (a range error, not UB).
  double a, b;
  std::string e;
  EXPECT_TRUE(TimingToAngles(revs[0].hits[0], 60 * kPi, &a, &b, &e)) << e;
  EXPECT_FALSE(TimingToAngles(revs[1].hits[0], 60 * kPi, &a, &b, &e));
}

}  // namespace
}  // namespace lps
