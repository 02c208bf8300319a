// lps_lh_bench: LPS's body tracker on the Lighthouse v2 recordings against
// motion capture, side by side with the Crazyflie's own estimates in the
// same logs (bench/lighthouse/REPORT.md).
//
//   lps_lh_bench --dataset DIR --config SITE.yaml [--out-dir DIR] [--json FILE]
//
// DIR holds folders of logNN / mocapNN.npy pairs (the folders' names are
// the recordings' classes). Every pair is read, tracked with the site's
// configuration and scored by mocap_score (clock, frame and lever arm
// fitted); the on-board crossing-beam and state estimates are scored the
// same way without a lever arm. A recording that cannot be read is reported
// and counted, and the others go on.
#include "mocap_score.h"
#include "npy.h"

#include <lps/cflog.h>
#include <lps/lh2_input.h>
#include <lps/site.h>

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

namespace fs = std::filesystem;
using lps::bench::EstimatedPose;

namespace {

std::vector<EstimatedPose> FromBody(const std::vector<lps::BodyEstimate>& est) {
  std::vector<EstimatedPose> v;
  v.reserve(est.size());
  for (const auto& e : est) {
    EstimatedPose p;
    p.t_us = static_cast<int64_t>(std::llround(e.t * 1e6));
    p.p = e.pose.T;
    p.C = e.pose.C;
    p.cov_p = e.cov.block<3, 3>(0, 0);
    p.ok = e.status == lps::SolveStatus::OK;
    v.push_back(p);
  }
  return v;
}

std::vector<EstimatedPose> FromPositions(const std::vector<lps::cflog::TimedPosition>& tp) {
  std::vector<EstimatedPose> v;
  for (const auto& t : tp) {
    EstimatedPose p;
    p.t_us = static_cast<int64_t>(t.t_us);
    p.p = t.p;
    p.ok = t.p.allFinite() && t.p.norm() > 0;
    v.push_back(p);
  }
  return v;
}

// Coverage over 100 ms windows that hold angles: the windows in which both
// transmitters were seen, one only, and of each the fraction with an OK pose.
struct Coverage {
  int both = 0, both_ok = 0, one = 0, one_ok = 0;
};
Coverage CoverageOf(const std::vector<lps::BodyEstimate>& est) {
  std::map<int64_t, std::pair<unsigned, bool>> w;  // window -> (transmitters seen, any OK)
  for (const auto& e : est) {
    auto& x = w[static_cast<int64_t>(std::floor(e.t / 0.1))];
    if (e.transmitter >= 0 && e.transmitter < 32) x.first |= 1u << e.transmitter;
    x.second = x.second || e.status == lps::SolveStatus::OK;
  }
  Coverage c;
  for (const auto& [k, x] : w) {
    const bool both = __builtin_popcount(x.first) >= 2;
    (both ? c.both : c.one) += 1;
    (both ? c.both_ok : c.one_ok) += x.second;
  }
  return c;
}

void Row(const char* what, const lps::bench::ScoreResult& r) {
  if (!r.ok) {
    std::printf("  %-22s not scored: %s\n", what, r.message.c_str());
    return;
  }
  std::printf("  %-22s n %6lld  mean %7.2f  rms %7.2f  p95 %7.2f  max %7.2f mm  jitter %6.3f mm (mocap %5.3f)", what,
              static_cast<long long>(r.n_scored), r.mean_mm, r.rms_mm, r.p95_mm, r.max_mm, r.jitter_mm, r.mocap_jitter_mm);
  if (r.nees_mean >= 0) {
    // OK poses further from motion capture than 5 of their largest sigmas:
    // wrong OK poses, whatever the NEES says of the others.
    int wrong = 0;
    for (size_t k = 0; k < r.err_mm.size(); ++k) wrong += r.sigma3_mm[k] > 0 && r.err_mm[k] > 5.0 / 3.0 * r.sigma3_mm[k];
    std::printf("  NEES %6.2f  >99.9%% %5.2f %%  wrong OK (> 5 sigma) %d", r.nees_mean, 100 * r.nees_outside_999, wrong);
  }
  std::printf("\n");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lps_lh_bench: Lighthouse v2 recordings against motion capture"};
  std::string dataset, config, out_dir, json_path;
  bool corrected = false, no_gyro = false;
  app.add_option("--dataset", dataset, "folder of recording folders (logNN + mocapNN.npy)")->required();
  app.add_option("--config", config, "site configuration (geometry: fixed_transmitters)")->required();
  app.add_option("--out-dir", out_dir, "write each recording's error plot (PNG) and pose CSV here");
  app.add_option("--json", json_path, "write the numbers as JSON");
  app.add_flag("--corrected-angles", corrected, "use the firmware's corrected angles");
  app.add_flag("--no-gyro", no_gyro, "leave the gyro out");
  CLI11_PARSE(app, argc, argv);

  lps::SiteConfig site;
  try {
    site = lps::LoadSite(config);
  } catch (const lps::ConfigError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 2;
  }
  if (site.bodies.size() != 1) {
    std::fprintf(stderr, "error: %s: expected one body\n", config.c_str());
    return 2;
  }
  const lps::Body& body = site.bodies[0];
  std::vector<std::pair<fs::path, fs::path>> pairs;
  std::error_code ec;
  for (const auto& d : fs::directory_iterator(dataset, ec)) {
    if (!d.is_directory()) continue;
    for (int i = 0; i < 100; ++i) {
      char ln[16], mn[24];
      std::snprintf(ln, sizeof ln, "log%02d", i);
      std::snprintf(mn, sizeof mn, "mocap%02d.npy", i);
      if (fs::exists(d.path() / ln) && fs::exists(d.path() / mn)) pairs.push_back({d.path() / ln, d.path() / mn});
    }
  }
  if (ec || pairs.empty()) {
    std::fprintf(stderr, "error: %s: no logNN / mocapNN.npy pairs found%s\n", dataset.c_str(), ec ? (": " + ec.message()).c_str() : "");
    return 2;
  }
  std::sort(pairs.begin(), pairs.end());
  if (!out_dir.empty()) fs::create_directories(out_dir, ec);
  lps::bench::ScoreOptions so;
  std::ofstream js;
  if (!json_path.empty()) js.open(json_path), js << "[\n";
  int failed = 0, n = 0;
  for (const auto& [log_path, mocap_path] : pairs) {
    const std::string name = log_path.parent_path().filename().string() + "/" + log_path.filename().string();
    lps::cflog::Log log;
    lps::cflog::ReadSummary rs;
    lps::cflog::ReadLog(log_path.string(), &log, &rs);
    if (log.version == 0) {
      std::printf("%s: not read: %s\n", name.c_str(), rs.message.c_str());
      ++failed;
      continue;
    }
    std::vector<double> data;
    int rows = 0, cols = 0;
    std::string err;
    std::vector<lps::bench::MocapSample> mocap;
    if (!lps::bench::ReadNpy2d(mocap_path.string(), &data, &rows, &cols, &err) ||
        !lps::bench::MocapFromArray(data, rows, cols, 0, 1, 1.0, 1.0, &mocap, &err)) {
      std::printf("%s: motion capture not read: %s\n", name.c_str(), err.c_str());
      ++failed;
      continue;
    }
    int64_t on = -1, off = -1;
    for (const auto& m : log.markers) (m.mode ? on : off) = static_cast<int64_t>(m.t_us);
    lps::Lh2Input in = lps::Lh2InputFromLog(log, site, body, corrected);
    if (no_gyro) in.imu.clear();
    lps::BodyTrackerStats st;
    const std::vector<lps::BodyEstimate> est = lps::TrackBody(in, site, body, &st);
    int64_t ok = 0;
    for (const auto& e : est) ok += e.status == lps::SolveStatus::OK;
    std::printf("%s: %zu revolutions, %lld OK (%.1f %%), %lld track starts, %lld lost, hits rejected %lld of %lld%s\n",
                name.c_str(), est.size(), static_cast<long long>(ok), est.empty() ? 0.0 : 100.0 * ok / est.size(),
                static_cast<long long>(st.starts), static_cast<long long>(st.lost), static_cast<long long>(st.hits_rejected),
                static_cast<long long>(in.hits), rs.ok ? "" : (" (log: " + rs.message + ")").c_str());
    if (st.still_updates + st.still_rejected > 0)
      std::printf("  standing still: %lld zero-velocity updates, %lld refused by their gate\n",
                  static_cast<long long>(st.still_updates), static_cast<long long>(st.still_rejected));
    const auto lps_r = lps::bench::ScoreTrajectory(FromBody(est), mocap, on, off, so);
    Row("LPS body tracker", lps_r);
    const Coverage cov = CoverageOf(est);
    std::printf("  coverage: both stations seen in %d of %d 100 ms windows, OK in %.1f %% of them; one station: OK in %.1f %%\n",
                cov.both, cov.both + cov.one, cov.both ? 100.0 * cov.both_ok / cov.both : 0.0,
                cov.one ? 100.0 * cov.one_ok / cov.one : 0.0);
    lps::bench::ScoreResult cb_r, ke_r;
    if (!log.crossing_beam.empty()) {
      cb_r = lps::bench::ScorePositions(FromPositions(log.crossing_beam), mocap, on, off, so);
      Row("on-board crossing beam", cb_r);
    }
    if (name.find("kalman") != std::string::npos && !log.state_estimate.empty()) {
      ke_r = lps::bench::ScorePositions(FromPositions(log.state_estimate), mocap, on, off, so);
      Row("on-board Kalman", ke_r);
    }
    if (lps_r.ok) std::printf("  fitted: clock offset %.3f ms, rate %.6f, lever (%.1f, %.1f, %.1f) mm\n", lps_r.offset_ms,
                              lps_r.scale, 1e3 * lps_r.lever.x(), 1e3 * lps_r.lever.y(), 1e3 * lps_r.lever.z());
    // Diagnostic, not the score: the same alignment with a spatial scale free
    // says how much of the error is the estimate's scale (the calibration's).
    lps::bench::ScoreOptions so_k = so;
    so_k.fit_space_scale = true;
    const auto k_r = lps::bench::ScoreTrajectory(FromBody(est), mocap, on, off, so_k);
    if (k_r.ok)
      std::printf("  diagnostic, spatial scale free: scale %.5f, mean %.2f, rms %.2f, max %.2f mm\n", k_r.space_scale,
                  k_r.mean_mm, k_r.rms_mm, k_r.max_mm);
    if (!out_dir.empty() && lps_r.ok) {
      std::string safe = name;
      std::replace(safe.begin(), safe.end(), '/', '_');
      if (!lps::bench::PlotError(lps_r, "LPS, " + name, (fs::path(out_dir) / (safe + ".png")).string(), &err))
        std::printf("  plot: %s\n", err.c_str());
      // Each scored pose: its error with what the tracker knew.
      std::ofstream ec(fs::path(out_dir) / (safe + "_errors.csv"));
      ec << "t_s,err_mm,sigma3_mm,speed_m_s,transmitter,hits_used,hits_rejected,position_sigma_mm,err_along_mm\n";
      for (size_t k = 0; k < lps_r.t_s.size(); ++k) {
        const lps::BodyEstimate& e = est[lps_r.pose_index[k]];
        ec << lps_r.t_s[k] << "," << lps_r.err_mm[k] << "," << lps_r.sigma3_mm[k] << "," << e.v.norm() << ","
           << e.transmitter << "," << e.hits_used << "," << e.hits_rejected << "," << 1e3 * e.position_sigma_m << ","
           << (e.v.norm() > 0 ? 1e3 * lps_r.err_m[k].dot(lps_r.R * e.v.normalized()) : 0.0) << "\n";
      }
    }
    if (js.is_open()) {
      auto obj = [&](const lps::bench::ScoreResult& r) {
        char b[512];
        if (!r.ok) return std::string("null");
        std::snprintf(b, sizeof b,
                      "{\"n\": %lld, \"mean_mm\": %.3f, \"rms_mm\": %.3f, \"p95_mm\": %.3f, \"max_mm\": %.3f, "
                      "\"jitter_mm\": %.4f, \"nees\": %.3f, \"nees_outside_999\": %.4f}",
                      static_cast<long long>(r.n_scored), r.mean_mm, r.rms_mm, r.p95_mm, r.max_mm, r.jitter_mm, r.nees_mean,
                      r.nees_outside_999);
        return std::string(b);
      };
      js << (n ? ",\n" : "") << "  {\"recording\": \"" << name << "\", \"revolutions\": " << est.size() << ", \"ok\": " << ok
         << ", \"windows_both\": " << cov.both << ", \"windows_both_ok\": " << cov.both_ok << ", \"windows_one\": " << cov.one
         << ", \"windows_one_ok\": " << cov.one_ok << ", \"lps\": " << obj(lps_r) << ", \"crossing_beam\": " << obj(cb_r) << ", \"kalman\": " << obj(ke_r) << "}";
    }
    ++n;
    failed += !lps_r.ok;
  }
  if (js.is_open()) js << "\n]\n";
  std::printf("%d recordings scored, %d failed\n", n, failed);
  return failed ? 1 : 0;
}
