#include "calibrate_stations.h"

#include "tool_util.h"

#include <lps/cflog.h>
#include <lps/lh2_input.h>
#include <lps/site.h>

#include <chrono>
#include <cstdio>
#include <fstream>

namespace lps::tools {

int CalibrateStationsTool(const StationCalibrateArgs& a) {
  SiteConfig site;
  Body body_copy;
  if (!LoadSiteAndBody(a.config, a.body, &site, &body_copy)) return 2;
  std::vector<Lh2Input> recs;
  int partial = 0;
  for (const auto& path : a.inputs) {
    cflog::Log log;
    cflog::ReadSummary rs;
    const bool complete = cflog::ReadLog(path, &log, &rs);
    if (!rs.message.empty()) std::fprintf(stderr, "%s: %s\n", complete ? "warning" : "error", rs.message.c_str());
    if (log.version == 0) return 2;
    partial += !complete;
    recs.push_back(Lh2InputFromLog(log, site, body_copy));
    if (a.no_gyro) recs.back().imu.clear();
    if (!a.quiet)
      std::fprintf(stderr, "%s: %zu revolutions, %lld hits, %zu gyro samples%s\n", path.c_str(), recs.back().revolutions.size(),
                   static_cast<long long>(recs.back().hits), recs.back().imu.size(), complete ? "" : " (read in part)");
  }
  const auto t0 = std::chrono::steady_clock::now();
  const StationCalibrationSummary s = CalibrateStations(recs, body_copy, a.options, &site);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("status: %s (%s)\n", ToString(s.status), s.message.c_str());
  std::printf("epochs %d, hits %lld, outliers %lld, iterations %d, residual RMS %.4f -> %.4f mrad, %.1f s (covariance %.1f s)\n", s.epochs,
              static_cast<long long>(s.hits), static_cast<long long>(s.outliers), s.iterations, 1e3 * s.initial_rms_rad,
              1e3 * s.final_rms_rad, secs, s.covariance_s);
  for (const auto& t : s.transmitters)
    std::printf("transmitter %d%s: moved %.2f mm, rotated %.3f mrad, sigma %.3f mm / %.4f mrad, residual RMS %.4f mrad over %lld hits\n",
                t.id, t.held ? " (held: the frame)" : "", 1e3 * t.moved_m, 1e3 * t.rotated_rad, 1e3 * t.position_sigma_m,
                1e3 * t.rotation_sigma_rad, 1e3 * t.rms_rad, static_cast<long long>(t.hits));
  if (s.status != StationCalibrationSummary::Status::kOk) return s.status == StationCalibrationSummary::Status::kInvalidInput ? 2 : 1;
  if (!a.out_config.empty()) {
    std::ofstream os(a.out_config);
    os << "# Calibrated by lps_calibrate --input-format cflog from " << a.inputs.size() << " recording(s): " << s.epochs
       << " epochs, residual RMS " << 1e3 * s.final_rms_rad << " mrad.\n"
       << SiteToYaml(site);
    if (!os) {
      std::fprintf(stderr, "error: %s: cannot write\n", a.out_config.c_str());
      return 2;
    }
    std::printf("wrote %s\n", a.out_config.c_str());
  }
  return partial ? 1 : 0;
}

}  // namespace lps::tools
