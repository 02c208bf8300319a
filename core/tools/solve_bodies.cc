#include "solve_bodies.h"

#include "tool_util.h"

#include <lps/angle_csv.h>
#include <lps/body_pose_csv.h>
#include <lps/lh2_input.h>
#include <lps/site.h>

#include <cstdio>
#include <fstream>
#include <iostream>

namespace lps::tools {

namespace {

// Reads the input; false (exit 2) when nothing could be read.
bool ReadInput(const BodySolveArgs& a, const SiteConfig& site, const Body& body, Lh2Input* in, bool* complete,
               std::string* what) {
  if (a.format == "angles") {
    CsvReadStats st;
    std::string err;
    int printed = 0;
    auto report = [&](const std::string& m) {
      if (++printed <= 20) std::fprintf(stderr, "%s\n", m.c_str());
      if (printed == 20) std::fprintf(stderr, "%s: further malformed rows are counted, not printed\n", a.input.c_str());
    };
    if (!ReadAngleCsv(a.input, site, &in->revolutions, &st, report, &err)) {
      std::fprintf(stderr, "error: %s\n", err.c_str());
      return false;
    }
    for (const auto& r : in->revolutions) in->hits += static_cast<int64_t>(r.hits.size());
    *complete = st.skipped == 0;
    *what = std::to_string(st.rows) + " rows (" + std::to_string(st.skipped) + " skipped)";
    return true;
  }
  cflog::Log log;
  cflog::ReadSummary rs;
  *complete = cflog::ReadLog(a.input, &log, &rs);
  if (!rs.message.empty()) std::fprintf(stderr, "%s: %s\n", *complete ? "warning" : "error", rs.message.c_str());
  if (log.version == 0) return false;  // the header was unusable: nothing read
  *in = Lh2InputFromLog(log, site, body, a.corrected);
  *what = std::to_string(rs.events) + " events, " + std::to_string(in->groups.repeats_dropped) +
          " repeated blocks dropped, " + std::to_string(in->unknown_transmitter) + " revolutions of unknown stations";
  if (!a.write_angles.empty()) {
    std::ofstream os(a.write_angles);
    WriteAngleHeader(os);
    for (const auto& r : in->revolutions) WriteAngleRows(os, r);
    if (!os) {
      std::fprintf(stderr, "error: %s: cannot write\n", a.write_angles.c_str());
      return false;
    }
  }
  return true;
}

}  // namespace

int SolveBodies(const BodySolveArgs& a) {
  SiteConfig site;
  Body body;
  if (!LoadSiteAndBody(a.config, a.body, &site, &body)) return 2;
  Lh2Input in;
  bool complete = true;
  std::string what;
  if (!ReadInput(a, site, body, &in, &complete, &what)) return 2;
  if (a.no_gyro) in.imu.clear();
  BodyTrackerStats st;
  const std::vector<BodyEstimate> est = TrackBody(in, site, body, &st);
  std::ofstream os(a.output);
  if (!os) {
    std::fprintf(stderr, "error: %s: cannot write\n", a.output.c_str());
    return 2;
  }
  WriteBodyPoseHeader(os);
  int64_t ok = 0;
  for (const auto& e : est) {
    WriteBodyPoseRow(os, body.id, e);
    ok += e.status == SolveStatus::OK;
  }
  os.flush();
  if (!os) {
    std::fprintf(stderr, "error: %s: write failed\n", a.output.c_str());
    return 2;
  }
  std::fprintf(stderr,
               "lps_solve: %s: %s; %zu revolutions, %lld hits, %zu IMU samples; %zu estimates, %lld OK; track starts "
               "%lld, lost %lld; hits used %lld, rejected %lld, invalid %lld%s\n",
               a.input.c_str(), what.c_str(), in.revolutions.size(), static_cast<long long>(in.hits), in.imu.size(),
               est.size(), static_cast<long long>(ok), static_cast<long long>(st.starts), static_cast<long long>(st.lost),
               static_cast<long long>(st.hits_used), static_cast<long long>(st.hits_rejected),
               static_cast<long long>(st.hits_invalid), complete ? "" : " (input read in part)");
  return complete ? 0 : 1;
}

}  // namespace lps::tools
