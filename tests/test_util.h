// Shared helpers for the test suites: the reference configuration, golden
// vectors, plugin loading, observations from simulated hits, motion scenarios.
#pragma once

#include <lps/config.h>
#include <lps/csv.h>
#include <lps/motion_scenarios.h>
#include <lps/pipeline.h>
#include <lps/plugin_host.h>
#include <lps/simulator.h>
#include <lps/solver.h>
#include <lps/timing.h>

#include <gtest/gtest.h>

#include <fstream>
#include <cstdint>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

namespace lps::test {

inline const Config& ReferenceConfig() {
  static const Config cfg = LoadConfig(std::string(LPS_SOURCE_DIR) + "/config/lps.yaml");
  return cfg;
}
inline const TransmitterCalibration& RefCal() { return ReferenceConfig().transmitters.at(0).calib; }
inline const LandmarkMap& RefMap() { return ReferenceConfig().landmarks; }

inline std::string VectorsDir() { return LPS_VECTORS_DIR; }

inline PluginHost& Plugins() {
  static PluginHost host = [] {
    PluginHost h;
    std::string e;
    if (!h.LoadDirectory(LPS_PLUGIN_DIR, &e)) ADD_FAILURE() << e;
    return h;
  }();
  return host;
}

inline std::unique_ptr<Solver> MakeSolver(const std::string& name, const SolverOptions& o = {}) {
  std::string e;
  SolverOptions opts = o.solver().empty() ? SolverOptions(name) : o;
  auto s = Plugins().Create(name, opts, &e);
  EXPECT_TRUE(s) << e;
  return s;
}

// Observations from exact (or given) hits of a frozen pose.
inline std::vector<Observation> ObservationsAt(const Pose& pose, const TransmitterCalibration& cal = RefCal(),
                                               const LandmarkMap& map = RefMap()) {
  std::vector<Observation> obs;
  for (const auto& h : ExactHits(cal, map, pose)) {
    Observation o;
    o.receiver_id = h.receiver_id;
    o.landmark = h.landmark;
    o.theta[0] = h.theta[0];
    o.theta[1] = h.theta[1];
    obs.push_back(o);
  }
  return obs;
}

inline SolveInput InputFor(const std::vector<Observation>& obs, const TransmitterCalibration& cal = RefCal(),
                           const LandmarkMap& map = RefMap()) {
  SolveInput in;
  in.calib = &cal;
  in.landmarks = &map;
  in.obs = obs.data();
  in.num_obs = static_cast<int>(obs.size());
  in.omega = cal.omega;
  return in;
}

// Observations of timed hits (a simulated or golden revolution) at rotor
// speed omega, landmarks from `map`. A hit whose timing does not convert, or
// whose receiver is not in the map, is a test failure naming it and is left
// out.
inline std::vector<Observation> ObservationsFromHits(const std::vector<TimingHit>& hits, double omega = RefCal().omega,
                                                     const LandmarkMap& map = RefMap()) {
  std::vector<Observation> obs;
  for (const auto& h : hits) {
    Observation o;
    o.receiver_id = h.receiver_id;
    const auto* lm = map.Find(h.receiver_id);
    if (!lm) {
      ADD_FAILURE() << "receiver " << h.receiver_id << " is not in the landmark map";
      continue;
    }
    o.landmark = lm->p;
    std::string e;
    if (!TimingToAngles(h, omega, &o.theta[0], &o.theta[1], &e)) {
      ADD_FAILURE() << "receiver " << h.receiver_id << ": " << e;
      continue;
    }
    obs.push_back(o);
  }
  return obs;
}

// A golden run of tests/data/vectors/<set>/ (timing.csv and truth.csv; both
// files' rows counted in `stats`).
struct GoldenRun {
  std::vector<TimedRevolution> revs;
  std::map<std::pair<int, int64_t>, Pose> truth;  // by (transmitter id, sweep)
  CsvReadStats stats;
};
// Reads set `set` ("static", "moving") into *g; a missing or unreadable file
// is a fatal failure naming it (wrap the call in ASSERT_NO_FATAL_FAILURE).
inline void ReadGoldenRun(const std::string& set, GoldenRun* g) {
  *g = GoldenRun{};
  std::string err;
  const std::string dir = VectorsDir() + "/" + set;
  ASSERT_TRUE(ReadTimingCsv(dir + "/timing.csv", &g->revs, &g->stats, nullptr, &err)) << err;
  ASSERT_TRUE(ReadTruthCsv(dir + "/truth.csv", &g->truth, &g->stats, nullptr, &err)) << err;
}

// The motion scenario `name` (lps/motion_scenarios.h); an unknown name is a
// test failure.
inline MotionScenario MotionScenarioByName(const std::string& name) {
  MotionScenario sc;
  std::string e;
  EXPECT_TRUE(MakeMotionScenario(name, &sc, &e)) << e;
  return sc;
}

// Minimal CSV reader for the golden vectors: header -> column index.
struct Csv {
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  int col(const std::string& name) const {
    for (size_t i = 0; i < header.size(); ++i)
      if (header[i] == name) return static_cast<int>(i);
    ADD_FAILURE() << "no column " << name;
    return 0;
  }
  double d(size_t r, const std::string& name) const { return std::stod(rows[r][col(name)]); }
  long long i(size_t r, const std::string& name) const { return std::stoll(rows[r][col(name)]); }
};
// Reads `path` into *c. A missing or empty file is a fatal failure naming the
// file, so the caller stops at once (wrap the call in ASSERT_NO_FATAL_FAILURE).
inline void ReadCsv(const std::string& path, Csv* c) {
  *c = Csv{};
  std::ifstream f(path);
  ASSERT_TRUE(f.good()) << "cannot open data file " << path;
  std::string line;
  auto split = [](const std::string& s) {
    std::vector<std::string> v;
    std::stringstream ss(s);
    std::string x;
    while (std::getline(ss, x, ',')) v.push_back(x);
    return v;
  };
  ASSERT_TRUE(static_cast<bool>(std::getline(f, line))) << "data file " << path << " is empty";
  c->header = split(line);
  while (std::getline(f, line))
    if (!line.empty()) c->rows.push_back(split(line));
  ASSERT_FALSE(c->rows.empty()) << "data file " << path << " has a header but no rows";
}

}  // namespace lps::test
