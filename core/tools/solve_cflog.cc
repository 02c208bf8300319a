#include "solve_cflog.h"

#include "tool_util.h"

#include <lps/body_pose_csv.h>
#include <lps/lh2_input.h>
#include <lps/site.h>

#include <cstdio>
#include <fstream>
#include <iostream>

namespace lps::tools {

int SolveCflog(const CflogSolveArgs& a) {
  SiteConfig site;
  Body body_storage;
  if (!LoadSiteAndBody(a.config, a.body, &site, &body_storage)) return 2;
  const Body* body = &body_storage;
  cflog::Log log;
  cflog::ReadSummary rs;
  const bool complete = cflog::ReadLog(a.input, &log, &rs);
  if (!rs.message.empty()) std::fprintf(stderr, "%s: %s\n", complete ? "warning" : "error", rs.message.c_str());
  if (log.version == 0) return 2;  // the header was unusable: nothing read
  Lh2Input in = Lh2InputFromLog(log, site, *body, a.corrected);
  if (a.no_gyro) in.imu.clear();
  BodyTrackerStats st;
  const std::vector<BodyEstimate> est = TrackBody(in, site, *body, &st);
  std::ofstream os(a.output);
  if (!os) {
    std::fprintf(stderr, "error: %s: cannot write\n", a.output.c_str());
    return 2;
  }
  WriteBodyPoseHeader(os);
  int64_t ok = 0;
  for (const auto& e : est) {
    WriteBodyPoseRow(os, body->id, e);
    ok += e.status == SolveStatus::OK;
  }
  os.flush();
  if (!os) {
    std::fprintf(stderr, "error: %s: write failed\n", a.output.c_str());
    return 2;
  }
  std::fprintf(stderr,
               "lps_solve: %s: %lld events, %lld revolutions (%lld repeated blocks dropped, %lld of unknown stations), "
               "%lld hits, %lld gyro samples; %zu estimates, %lld OK; track starts %lld, lost %lld; hits used %lld, "
               "rejected %lld, invalid %lld%s\n",
               a.input.c_str(), static_cast<long long>(rs.events), static_cast<long long>(in.revolutions.size()),
               static_cast<long long>(in.groups.repeats_dropped), static_cast<long long>(in.unknown_transmitter),
               static_cast<long long>(in.hits), static_cast<long long>(in.imu.size()), est.size(),
               static_cast<long long>(ok), static_cast<long long>(st.starts), static_cast<long long>(st.lost),
               static_cast<long long>(st.hits_used), static_cast<long long>(st.hits_rejected),
               static_cast<long long>(st.hits_invalid), complete ? "" : " (log read in part)");
  return complete ? 0 : 1;
}

}  // namespace lps::tools
