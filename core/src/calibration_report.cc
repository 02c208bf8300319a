// Outputs of lps_calibrate: the updated configuration, a Markdown report and
// the same numbers as JSON (lps/calibration_ba.h).
#include <lps/calibration_ba.h>

#include <nlohmann/json.hpp>
#include <yaml-cpp/yaml.h>

#include <Eigen/Eigenvalues>

#include <cmath>
#include <cstdio>
#include <sstream>

namespace lps::calib {

namespace {

std::string F(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

const char* Role(LandmarkEstimate::Role r) {
  switch (r) {
    case LandmarkEstimate::Role::kFixed: return "fixed";
    case LandmarkEstimate::Role::kPrior: return "prior";
    case LandmarkEstimate::Role::kFree: return "free";
    case LandmarkEstimate::Role::kLocated: return "located";
  }
  return "?";
}

Vec3 Sigma(const LandmarkEstimate& e) { return e.cov.diagonal().cwiseMax(0).cwiseSqrt(); }

// Angle between two unit normals, rad.
double NormalChange(const Plane& a, const Plane& b) {
  return std::atan2(a.n.cross(b.n).norm(), a.n.dot(b.n));
}

}  // namespace

std::string UpdatedConfigYaml(const std::string& yaml_text, int tx_id, const CalibrationResult& r) {
  YAML::Node root = YAML::Load(yaml_text);
  YAML::Node lms = root["landmarks"];
  for (size_t i = 0; i < lms.size(); ++i) {
    YAML::Node l = lms[i];
    const LandmarkEstimate* e = r.Find(l["id"].as<int>());
    if (!e || e->role == LandmarkEstimate::Role::kFixed) continue;
    l["x"] = F("%.7f", e->estimate.x());
    l["y"] = F("%.7f", e->estimate.y());
    l["z"] = F("%.7f", e->estimate.z());
    l["survey"] = "approximate";
    const Vec3 s = Sigma(*e) * 1e3;
    YAML::Node sig(YAML::NodeType::Sequence);
    for (int k = 0; k < 3; ++k) sig.push_back(F("%.5f", std::max(s[k], 1e-5)));
    sig.SetStyle(YAML::EmitterStyle::Flow);
    l["sigma_mm"] = sig;
    l.SetStyle(YAML::EmitterStyle::Flow);
  }
  YAML::Node txs = root["transmitters"];
  for (size_t i = 0; i < txs.size(); ++i) {
    if (txs[i]["id"].as<int>() != tx_id) continue;
    for (int m = 0; m < 2; ++m) {
      const PlaneEstimate& p = r.planes[m];
      if (!p.estimated) continue;
      YAML::Node pl = txs[i]["planes"][m];
      pl["a"] = F("%.10f", p.estimate.n.x());
      pl["b"] = F("%.10f", p.estimate.n.y());
      pl["c"] = F("%.10f", p.estimate.n.z());
      pl["d"] = F("%.9f", p.estimate.d);
      pl["sigma_normal_arcsec"] = F("%.4f", p.sigma_normal / kArcsec);
      pl["sigma_d_mm"] = F("%.5f", p.sigma_d * 1e3);
      pl.SetStyle(YAML::EmitterStyle::Flow);
    }
  }
  YAML::Emitter em;
  em << root;
  std::ostringstream os;
  os << "# Written by lps_calibrate (docs/calibration.md): the estimated landmarks carry survey: approximate\n"
     << "# and their 1-sigma (sigma_mm), estimated planes sigma_normal_arcsec and sigma_d_mm. Comments of the\n"
     << "# input configuration are not kept.\n"
     << em.c_str() << "\n";
  return os.str();
}

std::string MarkdownReport(const CalibrationInput& in, const CalibrationResult& r, const std::string& command) {
  std::ostringstream o;
  o << "# Calibration report\n\n";
  if (!command.empty()) o << "Command: `" << command << "`\n\n";
  o << "Status: **" << ToString(r.status) << "** — " << r.message << "\n\n";
  o << "Recording: " << in.source << ": " << r.revolutions << " revolutions in " << r.blocks << " pose blocks, "
    << in.hits.size() << " receiver hits. Time: " << F("%.2f", r.total_seconds) << " s total, "
    << F("%.2f", r.solve_seconds) << " s solving (" << r.iterations << " iterations), "
    << F("%.2f", r.covariance_seconds) << " s covariance.\n\n";
  o << "Calibration parameters: " << r.calibration_dof << " (rank " << r.rank
    << ", smallest normalised eigenvalue ratio " << F("%.3g", r.min_eigen_ratio) << "); chi2/dof "
    << F("%.3f", r.chi2_per_dof) << ".\n\n";
  o << "## Landmarks\n\n";
  o << "| id | role | x | y | z | shift mm | sigma x/y/z mm | hits | outliers | RMS sigma |\n";
  o << "| ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
  for (const auto& e : r.landmarks) {
    const Vec3 s = Sigma(e) * 1e3;
    o << "| " << e.id << (e.flagged ? " (flagged)" : "") << " | " << Role(e.role) << " | " << F("%.6f", e.estimate.x())
      << " | " << F("%.6f", e.estimate.y()) << " | " << F("%.6f", e.estimate.z()) << " | "
      << F("%.3f", 1e3 * (e.estimate - e.start).norm()) << " | "
      << (e.role == LandmarkEstimate::Role::kFixed ? std::string("—")
                                                   : F("%.4f", s.x()) + " / " + F("%.4f", s.y()) + " / " + F("%.4f", s.z()))
      << " | " << e.hits << " | " << e.outliers << " | " << F("%.2f", e.rms_sigma) << " |\n";
  }
  o << "\n## Planes\n\n";
  if (!r.planes[0].estimated) {
    o << "Not estimated (`--planes` estimates them).\n";
  } else {
    o << "Plane 1 defines the body frame: its azimuth and d are held, its tilt is estimated.\n\n";
    o << "| plane | a | b | c | d m | normal change arcsec | d change mm | sigma normal arcsec | sigma d mm |\n";
    o << "| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n";
    for (int m = 0; m < 2; ++m) {
      const PlaneEstimate& p = r.planes[m];
      o << "| " << m + 1 << " | " << F("%.9f", p.estimate.n.x()) << " | " << F("%.9f", p.estimate.n.y()) << " | "
        << F("%.9f", p.estimate.n.z()) << " | " << F("%.8f", p.estimate.d) << " | "
        << F("%.3f", NormalChange(p.start, p.estimate) / kArcsec) << " | " << F("%.4f", 1e3 * (p.estimate.d - p.start.d))
        << " | " << F("%.4f", p.sigma_normal / kArcsec) << " | " << F("%.5f", p.sigma_d * 1e3) << " |\n";
    }
  }
  o << "\n## Residuals (hit angles, in units of sigma = " << F("%.3f", in.calib.sigma / kArcsec) << " arcsec)\n\n";
  o << "| | plane hits | RMS | median abs | max abs |\n| --- | ---: | ---: | ---: | ---: |\n";
  o << "| start | " << r.initial.hits << " | " << F("%.3f", r.initial.rms_sigma) << " | "
    << F("%.3f", r.initial.median_abs_sigma) << " | " << F("%.2f", r.initial.max_abs_sigma) << " |\n";
  o << "| final (hits used) | " << r.final_.hits << " | " << F("%.3f", r.final_.rms_sigma) << " | "
    << F("%.3f", r.final_.median_abs_sigma) << " | " << F("%.2f", r.final_.max_abs_sigma) << " |\n";
  o << "\n## Outliers\n\n";
  o << r.outliers.size() << " outlier plane hits (|residual| above the threshold, left out of the final pass); "
    << r.rejected_revolutions.size() << " revolutions rejected (most of their hits outliers); flagged receivers: ";
  if (r.flagged_receivers.empty()) o << "none";
  for (size_t i = 0; i < r.flagged_receivers.size(); ++i) o << (i ? ", " : "") << r.flagged_receivers[i];
  o << ".\n\n";
  if (!r.undetermined_revolutions.empty()) {
    o << r.undetermined_revolutions.size()
      << " revolutions left out before the adjustment: their poses are not determined by their hits (sweeps:";
    for (size_t i = 0; i < r.undetermined_revolutions.size() && i < 100; ++i) o << " " << r.undetermined_revolutions[i];
    o << (r.undetermined_revolutions.size() > 100 ? " ...)" : ")") << ".\n\n";
  }
  if (!r.rejected_revolutions.empty()) {
    o << "Rejected revolutions (sweeps):";
    for (size_t i = 0; i < r.rejected_revolutions.size() && i < 100; ++i) o << " " << r.rejected_revolutions[i];
    o << (r.rejected_revolutions.size() > 100 ? " ..." : "") << "\n\n";
  }
  if (!r.outliers.empty()) {
    o << "| sweep | receiver | plane | residual sigma |\n| ---: | ---: | ---: | ---: |\n";
    for (size_t i = 0; i < r.outliers.size() && i < 50; ++i)
      o << "| " << r.outliers[i].sweep << " | " << r.outliers[i].receiver_id << " | " << r.outliers[i].plane << " | "
        << F("%.1f", r.outliers[i].residual_sigma) << " |\n";
    if (r.outliers.size() > 50) o << "\n(first 50 of " << r.outliers.size() << "; all in the JSON)\n";
  }
  o << "\nCeres: " << r.ceres_report << "\n";
  return o.str();
}

std::string JsonReport(const CalibrationInput& in, const CalibrationResult& r, const std::string& command) {
  nlohmann::json j;
  j["command"] = command;
  j["status"] = ToString(r.status);
  j["message"] = r.message;
  j["recording"] = {{"source", in.source},   {"revolutions", r.revolutions}, {"pose_blocks", r.blocks},
                    {"receiver_hits", in.hits.size()}};
  j["timing_s"] = {{"total", r.total_seconds}, {"solve", r.solve_seconds}, {"covariance", r.covariance_seconds}};
  j["iterations"] = r.iterations;
  j["calibration_dof"] = r.calibration_dof;
  j["rank"] = r.rank;
  j["min_eigen_ratio"] = r.min_eigen_ratio;
  j["chi2_per_dof"] = r.chi2_per_dof;
  j["landmarks"] = nlohmann::json::array();
  for (const auto& e : r.landmarks) {
    nlohmann::json l;
    l["id"] = e.id;
    l["role"] = Role(e.role);
    l["start_m"] = {e.start.x(), e.start.y(), e.start.z()};
    l["estimate_m"] = {e.estimate.x(), e.estimate.y(), e.estimate.z()};
    l["shift_mm"] = 1e3 * (e.estimate - e.start).norm();
    const Vec3 s = Sigma(e) * 1e3;
    l["sigma_mm"] = {s.x(), s.y(), s.z()};
    nlohmann::json c = nlohmann::json::array();
    for (int a = 0; a < 3; ++a)
      for (int b = 0; b < 3; ++b) c.push_back(e.cov(a, b));
    l["cov_m2"] = c;
    l["hits"] = e.hits;
    l["outliers"] = e.outliers;
    l["rms_sigma"] = e.rms_sigma;
    l["flagged"] = e.flagged;
    j["landmarks"].push_back(l);
  }
  j["planes"] = nlohmann::json::array();
  for (int m = 0; m < 2; ++m) {
    const PlaneEstimate& p = r.planes[m];
    j["planes"].push_back({{"plane", m + 1},
                           {"estimated", p.estimated},
                           {"start", {p.start.n.x(), p.start.n.y(), p.start.n.z(), p.start.d}},
                           {"estimate", {p.estimate.n.x(), p.estimate.n.y(), p.estimate.n.z(), p.estimate.d}},
                           {"normal_change_arcsec", NormalChange(p.start, p.estimate) / kArcsec},
                           {"d_change_mm", 1e3 * (p.estimate.d - p.start.d)},
                           {"sigma_normal_arcsec", p.sigma_normal / kArcsec},
                           {"sigma_d_mm", p.sigma_d * 1e3}});
  }
  auto stats = [](const ResidualStats& s) {
    return nlohmann::json{{"plane_hits", s.hits},
                          {"rms_sigma", s.rms_sigma},
                          {"median_abs_sigma", s.median_abs_sigma},
                          {"max_abs_sigma", s.max_abs_sigma}};
  };
  j["residuals"] = {{"start", stats(r.initial)}, {"final", stats(r.final_)}};
  j["outliers"] = nlohmann::json::array();
  for (const auto& o : r.outliers)
    j["outliers"].push_back(
        {{"sweep", o.sweep}, {"receiver", o.receiver_id}, {"plane", o.plane}, {"residual_sigma", o.residual_sigma}});
  j["rejected_revolutions"] = r.rejected_revolutions;
  j["undetermined_revolutions"] = r.undetermined_revolutions;
  j["flagged_receivers"] = r.flagged_receivers;
  j["ceres"] = r.ceres_report;
  return j.dump(2) + "\n";
}

}  // namespace lps::calib
