// lps_bench_plot: the latency distributions of lps_bench_e2e runs as a PNG.
//
//   lps_bench_plot --out latency.png [--title TEXT] [--filter SUBSTRING ...] run1.json [run2.json ...]
//
// One curve per case (every case of every file, or those whose legend
// contains one of the --filter texts): the exceedance probability P(latency > x) against the
// latency x, both on log axes, so the median (0.5), p99 (1e-2) and p99.9
// (1e-3) read off the y axis and the tail stays visible. Input: the
// "latency_distribution_us" arrays ([latency_us, rank fraction] pairs) that
// lps_bench_e2e writes into its --out JSON.
#include "png_options.h"

#include <CLI/CLI.hpp>
#include <cairo.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

namespace {

struct Curve {
  std::string label;
  std::vector<std::pair<double, double>> pts;  // latency µs, P(latency > x)
};

// Tableau 10.
const double kColors[10][3] = {{0.12, 0.47, 0.71}, {1.00, 0.50, 0.05}, {0.17, 0.63, 0.17}, {0.84, 0.15, 0.16},
                               {0.58, 0.40, 0.74}, {0.55, 0.34, 0.29}, {0.89, 0.47, 0.76}, {0.50, 0.50, 0.50},
                               {0.74, 0.74, 0.13}, {0.09, 0.75, 0.81}};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Plot lps_bench_e2e latency distributions (exceedance probability, log-log) as a PNG"};
  lps::plot::PngOptions png{"latency.png", "LPS end-to-end latency", 1100, 700};
  std::vector<std::string> files, filters;
  png.Add(app);
  app.add_option("--filter", filters, "only cases whose legend contains this text (repeatable: any of them)");
  std::string &out = png.out, &title = png.title;
  int &width = png.width, &height = png.height;
  app.add_option("files", files, "lps_bench_e2e JSON results")->required()->check(CLI::ExistingFile);
  CLI11_PARSE(app, argc, argv);

  std::vector<Curve> curves;
  int skipped = 0;
  for (const auto& f : files) {
    nlohmann::json j;
    try {
      std::ifstream in(f);
      in >> j;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "lps_bench_plot: %s: not JSON (%s), skipped\n", f.c_str(), e.what());
      ++skipped;
      continue;
    }
    const std::string label = j.value("label", "");
    for (const auto& c : j.value("cases", nlohmann::json::array())) {
      const auto it = c.find("latency_distribution_us");
      if (it == c.end() || !it->is_array() || it->empty() || !c.value("ok", false)) {
        std::fprintf(stderr, "lps_bench_plot: %s: a case without a latency distribution (failed run or an older "
                             "lps_bench_e2e), skipped\n", f.c_str());
        ++skipped;
        continue;
      }
      Curve cv;
      const std::string chain = c.value("chain_override", "");
      char buf[256];
      std::snprintf(buf, sizeof buf, "%s%s%s %dtx@%gHz %gs (p50 %.0f us)", label.empty() ? "" : (label + ": ").c_str(),
                    c.value("target", "?").c_str(), chain.empty() ? "" : ("/" + chain).c_str(),
                    c.value("transmitters", 0), c.value("rate_hz", 0.0), c.value("duration_s", 0.0),
                    c["latency_us"].value("p50", 0.0));
      cv.label = buf;
      bool keep = filters.empty();
      for (const auto& f : filters) keep |= cv.label.find(f) != std::string::npos;
      if (!keep) continue;
      for (const auto& p : *it) cv.pts.emplace_back(p[0].get<double>(), 1.0 - p[1].get<double>());
      curves.push_back(std::move(cv));
    }
  }
  if (curves.empty()) {
    std::fprintf(stderr, "lps_bench_plot: nothing to plot (%d skipped)\n", skipped);
    return 1;
  }

  // Axes: x = log10 latency (µs), y = log10 P(latency > x).
  double xmin = 1e9, xmax = 0, ymin = 1.0;
  for (const auto& c : curves)
    for (const auto& [x, y] : c.pts) {
      xmin = std::min(xmin, x), xmax = std::max(xmax, x);
      if (y > 0) ymin = std::min(ymin, y);
    }
  const double lx0 = std::floor(std::log10(std::max(xmin, 1.0))), lx1 = std::ceil(std::log10(std::max(xmax, 10.0)));
  const double ly0 = std::max(-5.0, std::floor(std::log10(ymin))), ly1 = 0.0;

  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_ARGB32, width, height);
  cairo_t* cr = cairo_create(surf);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  const double L = 80, R = width - 20.0, T = 50, B = height - 60.0;
  auto X = [&](double us) { return L + (std::log10(us) - lx0) / (lx1 - lx0) * (R - L); };
  auto Y = [&](double p) { return T + (ly1 - std::log10(std::max(p, std::pow(10.0, ly0)))) / (ly1 - ly0) * (B - T); };
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 13);
  // Grid and tick labels at decades (and 2, 5 on x).
  cairo_set_line_width(cr, 1);
  char buf[64];
  for (double d = lx0; d <= lx1 + 1e-9; d += 1)
    for (double m : {1.0, 2.0, 5.0}) {
      const double us = m * std::pow(10.0, d);
      if (std::log10(us) > lx1 + 1e-9) break;
      cairo_set_source_rgb(cr, m == 1 ? 0.8 : 0.92, m == 1 ? 0.8 : 0.92, m == 1 ? 0.8 : 0.92);
      cairo_move_to(cr, X(us), T);
      cairo_line_to(cr, X(us), B);
      cairo_stroke(cr);
      cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
      if (us >= 1000)
        std::snprintf(buf, sizeof buf, "%g ms", us / 1000);
      else
        std::snprintf(buf, sizeof buf, "%g us", us);
      cairo_move_to(cr, X(us) - 18, B + 18);
      cairo_show_text(cr, buf);
    }
  for (double d = ly0; d <= ly1 + 1e-9; d += 1) {
    const double p = std::pow(10.0, d);
    cairo_set_source_rgb(cr, 0.8, 0.8, 0.8);
    cairo_move_to(cr, L, Y(p));
    cairo_line_to(cr, R, Y(p));
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    std::snprintf(buf, sizeof buf, d == 0 ? "1" : "1e%d", static_cast<int>(d));
    cairo_move_to(cr, L - 42, Y(p) + 4);
    cairo_show_text(cr, buf);
  }
  cairo_set_source_rgb(cr, 0.9, 0.6, 0.6);  // the median
  cairo_move_to(cr, L, Y(0.5));
  cairo_line_to(cr, R, Y(0.5));
  cairo_stroke(cr);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_rectangle(cr, L, T, R - L, B - T);
  cairo_stroke(cr);
  cairo_set_font_size(cr, 16);
  cairo_move_to(cr, L, T - 18);
  cairo_show_text(cr, title.c_str());
  cairo_set_font_size(cr, 13);
  cairo_move_to(cr, (L + R) / 2 - 160, B + 42);
  cairo_show_text(cr, "latency x = pose received - timing written (log scale)");
  cairo_save(cr);
  cairo_move_to(cr, 22, (T + B) / 2 + 70);
  cairo_rotate(cr, -M_PI / 2);
  cairo_show_text(cr, "P(latency > x)  (0.5 = median)");
  cairo_restore(cr);

  // Curves (step functions), then the legend on a white box, bottom right.
  cairo_set_line_width(cr, 2);
  for (size_t k = 0; k < curves.size(); ++k) {
    const double* col = kColors[k % 10];
    cairo_set_source_rgb(cr, col[0], col[1], col[2]);
    const auto& pts = curves[k].pts;
    cairo_move_to(cr, X(pts[0].first), Y(1.0));
    double prev = 1.0;
    for (const auto& [x, y] : pts) {
      cairo_line_to(cr, X(x), Y(prev));
      cairo_line_to(cr, X(x), Y(y));
      prev = y;
      if (y <= 0) break;
    }
    cairo_stroke(cr);
  }
  const double nc = static_cast<double>(curves.size());
  cairo_set_source_rgba(cr, 1, 1, 1, 0.9);
  cairo_rectangle(cr, R - 440, B - 18.0 * nc - 22, 436, 18.0 * nc + 18);
  cairo_fill(cr);
  for (size_t k = 0; k < curves.size(); ++k) {
    const double* col = kColors[k % 10];
    cairo_set_source_rgb(cr, col[0], col[1], col[2]);
    const double ly = B - 18.0 * static_cast<double>(curves.size() - k) - 8;
    cairo_move_to(cr, R - 430, ly);
    cairo_line_to(cr, R - 405, ly);
    cairo_stroke(cr);
    cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
    cairo_move_to(cr, R - 400, ly + 4);
    cairo_show_text(cr, curves[k].label.c_str());
  }
  cairo_destroy(cr);
  const cairo_status_t st = cairo_surface_write_to_png(surf, out.c_str());
  cairo_surface_destroy(surf);
  if (st != CAIRO_STATUS_SUCCESS) {
    std::fprintf(stderr, "lps_bench_plot: cannot write %s: %s\n", out.c_str(), cairo_status_to_string(st));
    return 1;
  }
  std::printf("wrote %s (%zu curves, %d skipped)\n", out.c_str(), curves.size(), skipped);
  return 0;
}
