// lps_track_plot: position error against time with the reported +-3 sigma
// envelope, per axis, for one motion scenario, as a PNG.
//
//   lps_track_plot --scenario circle_0.5 --out track_error.png
//
// Runs the default configuration's Pipeline over the scenario through
// lps::EvaluateTracking (the same run as lps_accuracy's tracking section) and
// draws, for x, y and z: the error of each pose (dots: OK in colour, flagged
// HIGH_RESIDUAL in grey; failed revolutions as ticks at the bottom) and the
// band +-3 sqrt(P_ii) of the covariance reported with it. An honest
// covariance keeps 99.7 % of the dots of each axis inside its band.
#include <lps/config.h>
#include <lps/motion_scenarios.h>
#include <lps/plugin_host.h>
#include <lps/track_eval.h>

#include "png_options.h"

#include <CLI/CLI.hpp>
#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

int main(int argc, char** argv) {
  CLI::App app{"Plot position error and the reported +-3 sigma envelope against time for a motion scenario"};
  std::string config_path = lps::DefaultConfigPath(), plugin_dir = lps::PluginHost::DefaultPluginDir();
  std::string scenario = "circle_0.5";
  lps::plot::PngOptions png{"track_error.png", "", 1100, 820, 300};
  int revolutions = 0;
  double t_max = 0;
  app.add_option("--config", config_path, "configuration (default: the reference configuration)");
  app.add_option("--plugin-dir", plugin_dir, "solver plugin directory");
  app.add_option("--scenario", scenario, "motion scenario (lps_sim --list-scenarios)");
  app.add_option("--revolutions,-n", revolutions, "revolutions (default: the scenario's duration)");
  app.add_option("--t-max", t_max, "plot only the first t_max seconds (0 = all)");
  png.Add(app, "plot title (default: scenario, chain and the summary numbers)");
  std::string &out = png.out, &title = png.title;
  int &width = png.width, &height = png.height;
  CLI11_PARSE(app, argc, argv);

  lps::Config cfg;
  try {
    cfg = lps::LoadConfig(config_path);
  } catch (const std::exception& e) {
    std::cerr << e.what() << "\n";
    return 2;
  }
  lps::PluginHost host;
  std::string err;
  if (!host.LoadDirectory(plugin_dir, &err)) std::cerr << "note: " << err << "\n";
  lps::MotionScenario sc;
  if (!lps::MakeMotionScenario(scenario, &sc, &err)) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  lps::TrackEvalOptions o;
  o.revolutions = revolutions;
  o.keep_records = true;
  o.noise_free_pass = false;
  lps::TrackEvalResult r;
  if (!lps::EvaluateTracking(host, cfg, sc, o, &r, &err)) {
    std::cerr << "error: " << err << "\n";
    return 2;
  }
  std::vector<const lps::TrackRecord*> recs;
  for (const auto& rec : r.records)
    if (t_max <= 0 || rec.t_s <= t_max) recs.push_back(&rec);
  if (recs.empty()) {
    std::cerr << "error: no revolutions to plot\n";
    return 1;
  }
  const double t0 = 0, t1 = recs.back()->t_s;
  if (title.empty())
    title = sc.description + " via " +
            (cfg.tracking.estimator == lps::TrackingOptions::Estimator::kTracker ? "the tracker seeded by " : "") +
            r.chain;
  char summary[300];
  std::snprintf(summary, sizeof summary,
                "after the 1 s warm-up: pos RMSE / static CRLB %.2f, mean NEES %.1f (ideal 6), %.1f %% of OK poses "
                "outside the 99.9 %% gate, %.1f %% OK",
                r.pos_ratio, r.mean_nees, 100 * r.gate_fraction, 100 * r.ok_fraction);

  // Common y scale (mm) for the three panels: the 99th percentile of |error| and 3 sigma.
  std::vector<double> mags;
  for (const auto* rec : recs) {
    if (!lps::HasPose(rec->status)) continue;
    for (int a = 0; a < 3; ++a) {
      mags.push_back(std::fabs(rec->error[a]) * 1e3);
      if (rec->has_covariance) mags.push_back(3e3 * std::sqrt(std::max(0.0, rec->covariance(a, a))));
    }
  }
  std::sort(mags.begin(), mags.end());
  double ymax = mags.empty() ? 1.0 : mags[static_cast<size_t>(0.99 * static_cast<double>(mags.size() - 1))] * 1.15;
  if (!(ymax > 0)) ymax = 1.0;

  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height);
  cairo_t* cr = cairo_create(surf);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  const double L = 80, R = width - 20.0, top = 62, bottom = height - 50.0, gap = 28;
  const double ph = (bottom - top - 2 * gap) / 3;
  auto X = [&](double t) { return L + (t - t0) / std::max(1e-9, t1 - t0) * (R - L); };
  cairo_set_font_size(cr, 14);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_move_to(cr, L, 22);
  cairo_show_text(cr, title.c_str());
  cairo_set_font_size(cr, 12);
  cairo_move_to(cr, L, 42);
  cairo_show_text(cr, summary);
  const char* axis_name[3] = {"x", "y", "z"};
  const double col[3][3] = {{0.12, 0.47, 0.71}, {0.84, 0.15, 0.16}, {0.17, 0.63, 0.17}};
  char buf[128];
  for (int a = 0; a < 3; ++a) {
    const double T = top + a * (ph + gap), B = T + ph, mid = (T + B) / 2;
    auto Y = [&](double mm) { return mid - std::clamp(mm / ymax, -1.0, 1.0) * (ph / 2); };
    // Envelope: +-3 sigma of the reported covariance, as a band between consecutive poses.
    cairo_set_source_rgba(cr, col[a][0], col[a][1], col[a][2], 0.18);
    for (size_t k = 0; k + 1 < recs.size(); ++k) {
      const auto *p = recs[k], *q = recs[k + 1];
      if (!lps::HasPose(p->status) || !p->has_covariance || q->t_s - p->t_s > 0.1) continue;
      const double s = 3e3 * std::sqrt(std::max(0.0, p->covariance(a, a)));
      cairo_rectangle(cr, X(p->t_s), Y(s), X(q->t_s) - X(p->t_s) + 0.5, Y(-s) - Y(s));
    }
    cairo_fill(cr);
    // Grid, zero line and labels.
    cairo_set_line_width(cr, 1);
    cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
    for (double f : {-1.0, -0.5, 0.5, 1.0}) {
      cairo_move_to(cr, L, Y(f * ymax));
      cairo_line_to(cr, R, Y(f * ymax));
    }
    for (double t = 0; t <= t1 + 1e-9; t += t1 > 30 ? 5 : (t1 > 8 ? 2 : 1)) {
      cairo_move_to(cr, X(t), T);
      cairo_line_to(cr, X(t), B);
    }
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.5, 0.5, 0.5);
    cairo_move_to(cr, L, mid);
    cairo_line_to(cr, R, mid);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    cairo_set_font_size(cr, 11);
    for (double f : {-1.0, 0.0, 1.0}) {
      std::snprintf(buf, sizeof buf, "%.2f", f * ymax);
      cairo_move_to(cr, L - 46, Y(f * ymax) + 4);
      cairo_show_text(cr, buf);
    }
    // Points: OK in colour, flagged in grey; failures as ticks below.
    int inside = 0, n = 0;
    for (const auto* p : recs) {
      if (!lps::HasPose(p->status)) {
        cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
        cairo_rectangle(cr, X(p->t_s) - 0.5, B - 6, 1.0, 6);
        cairo_fill(cr);
        continue;
      }
      const double e = p->error[a] * 1e3;
      if (p->status == lps::SolveStatus::OK) {
        cairo_set_source_rgb(cr, col[a][0], col[a][1], col[a][2]);
        if (p->scored && p->has_covariance) {
          ++n;
          inside += std::fabs(e) <= 3e3 * std::sqrt(std::max(0.0, p->covariance(a, a)));
        }
      } else {
        cairo_set_source_rgb(cr, 0.6, 0.6, 0.6);
      }
      cairo_arc(cr, X(p->t_s), Y(e), 1.6, 0, 2 * M_PI);
      cairo_fill(cr);
    }
    cairo_set_source_rgb(cr, 0, 0, 0);
    cairo_rectangle(cr, L, T, R - L, B - T);
    cairo_stroke(cr);
    cairo_set_font_size(cr, 13);
    std::snprintf(buf, sizeof buf, "%s error (mm); band = reported +-3 sigma; %.1f %% of OK poses inside (99.7 %% if honest)",
                  axis_name[a], n ? 100.0 * inside / n : 0.0);
    cairo_move_to(cr, L + 8, T + 16);
    cairo_show_text(cr, buf);
  }
  cairo_set_font_size(cr, 12);
  cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
  for (double t = 0; t <= t1 + 1e-9; t += t1 > 30 ? 5 : (t1 > 8 ? 2 : 1)) {
    std::snprintf(buf, sizeof buf, "%g", t);
    cairo_move_to(cr, X(t) - 6, bottom + 16);
    cairo_show_text(cr, buf);
  }
  cairo_move_to(cr, (L + R) / 2 - 150, bottom + 36);
  cairo_show_text(cr, "time since the first strobe (s); grey: flagged poses; ticks: no pose");
  cairo_destroy(cr);
  const cairo_status_t st = cairo_surface_write_to_png(surf, out.c_str());
  cairo_surface_destroy(surf);
  if (st != CAIRO_STATUS_SUCCESS) {
    std::fprintf(stderr, "lps_track_plot: cannot write %s: %s\n", out.c_str(), cairo_status_to_string(st));
    return 1;
  }
  std::printf("wrote %s (%zu revolutions, chain %s)\n", out.c_str(), recs.size(), r.chain.c_str());
  return 0;
}
