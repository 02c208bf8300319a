// The offline tools end to end: lps_sim -> lps_solve, malformed rows reported
// with line numbers and skipped, the run going on.
#include "test_util.h"

#include <cstdio>
#include <filesystem>
#include <fstream>

#include <unistd.h>

namespace lps {
namespace {

namespace fs = std::filesystem;

std::string Shell(const std::string& cmd, int* status) {
  std::string out;
  FILE* f = popen((cmd + " 2>&1").c_str(), "r");
  if (!f) return out;
  char buf[4096];
  while (size_t n = fread(buf, 1, sizeof buf, f)) out.append(buf, n);
  *status = pclose(f);
  return out;
}

class Tools : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("lps_tools_test_" + std::to_string(getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string P(const std::string& f) const { return (dir_ / f).string(); }
  std::string Bin(const std::string& t) const { return std::string(LPS_BIN_DIR) + "/" + t; }
  fs::path dir_;
};

TEST_F(Tools, SimulateAndSolveWithTruth) {
  int st;
  std::string out = Shell(Bin("lps_sim") + " --trajectory random -n 40 --seed 3 --timing " + P("t.csv") + " --truth " +
                            P("g.csv"),
                        &st);
  ASSERT_EQ(st, 0) << out;
  out = Shell(Bin("lps_solve") + " -q --estimator chain --solver 'closed_form_3pt>ml_refine' -i " + P("t.csv") + " -o " + P("p.csv") +
                " --truth " + P("g.csv"),
            &st);
  ASSERT_EQ(st, 0) << out;
  EXPECT_NE(out.find("40 revolutions"), std::string::npos) << out;
  EXPECT_NE(out.find("OK=40"), std::string::npos) << out;
  test::Csv csv;
  ASSERT_NO_FATAL_FAILURE(test::ReadCsv(P("p.csv"), &csv));
  ASSERT_EQ(csv.rows.size(), 40u);
  EXPECT_EQ(csv.header.size(), 17u + 36u + 1u);
  EXPECT_EQ(csv.header[4], "x");
  EXPECT_EQ(csv.header[17 + 35], "cov_35");
  EXPECT_EQ(csv.header.back(), "hits_rejected");
  EXPECT_EQ(csv.rows[0][3], "closed_form_3pt>ml_refine");
}

TEST_F(Tools, MalformedRowsAreReportedAndSkipped) {
  {
    std::ofstream f(P("bad.csv"));
    f << "transmitter_id,sweep,receiver_id,t0_ns,t1_ns,t2_ns\n";
    // A good revolution from the golden static vectors (sweep 0).
    test::Csv g;
    ASSERT_NO_FATAL_FAILURE(test::ReadCsv(test::VectorsDir() + "/static/timing.csv", &g));
    ASSERT_GE(g.rows.size(), 6u);
    for (int r = 0; r < 6; ++r) {
      for (size_t c = 0; c < g.rows[r].size(); ++c) f << (c ? "," : "") << g.rows[r][c];
      f << "\n";
    }
    f << "1,1,2,17000,abc,18000\n";                 // line 8: not an integer
    f << "1,1,2\n";                                // line 9: too few fields
    f << "9,2,1,1700000000000000000,1700000000000000001,1700000000000000002\n";  // unknown transmitter
    f << "1,3,77,1700000000000000000,1700000000000000001,1700000000000000002\n";  // unknown receiver
  }
  int st;
  const std::string out = Shell(Bin("lps_solve") + " --estimator chain -i " + P("bad.csv") + " -o " + P("p.csv"), &st);
  ASSERT_EQ(st, 0) << out;
  EXPECT_NE(out.find("bad.csv:8: t1_ns 'abc' is not an integer"), std::string::npos) << out;
  EXPECT_NE(out.find("bad.csv:9: expected 6 fields"), std::string::npos) << out;
  EXPECT_NE(out.find("transmitter 9 is not in the configuration"), std::string::npos) << out;
  EXPECT_NE(out.find("receiver 77: unknown receiver id"), std::string::npos) << out;
  EXPECT_NE(out.find("skipped: 2 malformed rows, 2 hits, 1 revolutions"), std::string::npos) << out;
  // The good revolution was still solved, the one without valid hits reported.
  test::Csv csv;
  ASSERT_NO_FATAL_FAILURE(test::ReadCsv(P("p.csv"), &csv));
  ASSERT_GE(csv.rows.size(), 1u);
  EXPECT_EQ(csv.rows[0][2], "OK");
}

// Angular-rate input offline: lps_sim writes the gyro of the trajectory,
// lps_solve --gyro feeds it to the tracker. Rotation error drops (the same
// timings with and without the gyro, fixed seed); a broken gyro row is
// reported with its line and skipped, the run goes on.
TEST_F(Tools, GyroCsvImprovesRotationAndBadRowsAreReported) {
  int st;
  std::string out = Shell(Bin("lps_sim") + " --scenario circle_0.5 -n 240 --seed 5 --timing " + P("t.csv") +
                              " --truth " + P("g.csv") + " --gyro " + P("w.csv"),
                          &st);
  ASSERT_EQ(st, 0) << out;
  EXPECT_NE(out.find("gyro samples at 200 Hz"), std::string::npos) << out;
  {
    // Two broken rows appended: malformed, and earlier than the last one.
    std::ofstream f(P("w.csv"), std::ios::app);
    f << "1700000000000000000,0.1,abc,0\n";
    f << "1700000000000000000,0.1,0.1,0\n";
  }
  auto rot_rms = [](const std::string& o) {
    const size_t i = o.find("rotation RMS ");
    return i == std::string::npos ? -1.0 : std::atof(o.c_str() + i + 13);
  };
  const std::string base = Bin("lps_solve") + " -q -i " + P("t.csv") + " -o " + P("p.csv") + " --truth " + P("g.csv");
  const std::string without = Shell(base, &st);
  ASSERT_EQ(st, 0) << without;
  const std::string with = Shell(base + " --gyro " + P("w.csv"), &st);
  ASSERT_EQ(st, 0) << with;
  EXPECT_NE(with.find("w.csv:" + std::to_string(1 + 1601 + 1) + ": malformed gyro row"), std::string::npos) << with;
  EXPECT_NE(with.find("not after the previous row's; skipped"), std::string::npos) << with;
  EXPECT_NE(with.find("gyro: 1601 samples read"), std::string::npos) << with;
  EXPECT_NE(with.find("2 malformed rows skipped"), std::string::npos) << with;
  const double r0 = rot_rms(without), r1 = rot_rms(with);
  ASSERT_GT(r0, 0) << without;
  ASSERT_GT(r1, 0) << with;
  EXPECT_LT(r1, 0.9 * r0) << without << with;
  // A gyro on a transmitter that is not configured is refused at start.
  const std::string bad = Shell(base + " --gyro " + P("w.csv") + " --gyro-transmitter 99", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(bad.find("--gyro-transmitter 99 is not in the configuration"), std::string::npos) << bad;
}

TEST_F(Tools, UnknownSolverListsAvailable) {
  int st;
  const std::string out =
      Shell(Bin("lps_solve") + " --solver nope -i " + test::VectorsDir() + "/static/timing.csv -o " + P("p.csv"), &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(out.find("unknown solver 'nope'; available: "), std::string::npos) << out;
  EXPECT_NE(out.find("closed_form_3pt"), std::string::npos) << out;
}

TEST_F(Tools, BadConfigNamesTheField) {
  {
    std::ofstream f(P("c.yaml"));
    f << "transmitters:\n  - id: 1\n    rev_per_s: 0\n";
  }
  int st;
  const std::string out = Shell(Bin("lps_solve") + " --config " + P("c.yaml") + " -i x -o y", &st);
  EXPECT_NE(st, 0);
  EXPECT_NE(out.find("c.yaml"), std::string::npos) << out;
  EXPECT_NE(out.find("missing field"), std::string::npos) << out;
}

}  // namespace
}  // namespace lps
