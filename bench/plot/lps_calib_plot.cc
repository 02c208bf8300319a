// lps_calib_plot: per landmark, the error before and after calibration, with
// the reported sigma, as a PNG (bench/calibration).
//
//   lps_calib_bench --seeds 1 --room --csv landmarks.csv
//   lps_calib_plot --csv landmarks.csv --out landmarks.png
//
// One panel per case of the CSV (case,landmark,before_mm,after_mm,sigma_mm;
// the case name may contain commas),
// one column per estimated landmark on a logarithmic millimetre axis: the
// starting error (grey bar), the error after calibration (blue dot) and the
// reported sigma (sqrt of the covariance trace, black bar from 0 to 3 sigma:
// an honest sigma keeps the dot below the bar's top nearly always). The
// issue's bound, 0.1 mm, is drawn as a red line. Malformed rows are reported
// with their line number and skipped.
#include "png_options.h"

#include <CLI/CLI.hpp>
#include <cairo.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

namespace {

struct Row {
  int id = 0;
  double before = 0, after = 0, sigma = 0;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Plot per-landmark calibration error before and after, with the reported sigma"};
  std::string csv;
  lps::plot::PngOptions png{"calibration_landmarks.png", "lps_calibrate: landmark error before and after, with 3 sigma",
                            1100, 520};
  double bound_mm = 0.1;
  app.add_option("--csv", csv, "lps_calib_bench --csv output")->required();
  app.add_option("--bound-mm", bound_mm, "the accuracy bound drawn as a line (mm)");
  png.Add(app);
  std::string &out = png.out, &title = png.title;
  int &width = png.width, &height = png.height;
  CLI11_PARSE(app, argc, argv);

  std::ifstream in(csv);
  if (!in) {
    std::cerr << "error: " << csv << ": cannot read\n";
    return 2;
  }
  std::vector<std::string> order;
  std::map<std::string, std::vector<Row>> cases;
  std::string line;
  int lineno = 0, skipped = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (lineno == 1 || line.empty()) continue;  // header
    std::vector<std::string> f;
    std::stringstream ss(line);
    std::string x;
    while (std::getline(ss, x, ',')) f.push_back(x);
    // The case name may contain commas: the last four fields are the numbers.
    Row r;
    bool ok = f.size() >= 5;
    std::string name;
    try {
      if (ok) {
        const size_t n = f.size();
        for (size_t i = 0; i + 4 < n; ++i) name += (i ? "," : "") + f[i];
        r.id = std::stoi(f[n - 4]);
        r.before = std::stod(f[n - 3]);
        r.after = std::stod(f[n - 2]);
        r.sigma = std::stod(f[n - 1]);
      }
    } catch (const std::exception&) {
      ok = false;
    }
    if (!ok || !(r.before >= 0) || !(r.after >= 0) || !(r.sigma >= 0)) {
      std::cerr << csv << ":" << lineno << ": expected case,landmark,before_mm,after_mm,sigma_mm (non-negative numbers); skipped\n";
      ++skipped;
      continue;
    }
    if (!cases.count(name)) order.push_back(name);
    cases[name].push_back(r);
  }
  if (order.empty()) {
    std::cerr << "error: " << csv << ": no rows\n";
    return 2;
  }

  // Log axis from 1e-3 to 100 mm.
  const double lo = std::log10(1e-3), hi = std::log10(100.0);
  cairo_surface_t* surf = cairo_image_surface_create(CAIRO_FORMAT_RGB24, width, height);
  cairo_t* cr = cairo_create(surf);
  cairo_set_source_rgb(cr, 1, 1, 1);
  cairo_paint(cr);
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 14);
  cairo_set_source_rgb(cr, 0, 0, 0);
  cairo_move_to(cr, 70, 22);
  cairo_show_text(cr, title.c_str());
  cairo_set_font_size(cr, 11);
  cairo_move_to(cr, 70, 40);
  cairo_show_text(cr, "grey: error before (starting survey); blue: error after; black: reported 3 sigma; red: bound");

  const double L = 70, R = width - 20, T = 60, B = height - 60;
  auto Y = [&](double mm) { return B - (std::log10(std::max(mm, 1e-3)) - lo) / (hi - lo) * (B - T); };
  // Grid and axis labels.
  cairo_set_line_width(cr, 1);
  for (int e = -3; e <= 2; ++e) {
    cairo_set_source_rgb(cr, 0.85, 0.85, 0.85);
    cairo_move_to(cr, L, Y(std::pow(10.0, e)));
    cairo_line_to(cr, R, Y(std::pow(10.0, e)));
    cairo_stroke(cr);
    char b[32];
    std::snprintf(b, sizeof b, "%g mm", std::pow(10.0, e));
    cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
    cairo_move_to(cr, 8, Y(std::pow(10.0, e)) + 4);
    cairo_show_text(cr, b);
  }
  cairo_set_source_rgb(cr, 0.85, 0.1, 0.1);
  cairo_set_line_width(cr, 1.5);
  cairo_move_to(cr, L, Y(bound_mm));
  cairo_line_to(cr, R, Y(bound_mm));
  cairo_stroke(cr);

  size_t columns = 0;
  for (const auto& c : order) columns += cases[c].size();
  const double gap = 30;  // between panels
  const double colw = (R - L - gap * static_cast<double>(order.size() - 1)) / static_cast<double>(columns);
  double x = L;
  for (const auto& c : order) {
    const auto& rows = cases[c];
    const double x0 = x;
    for (const Row& r : rows) {
      const double cx = x + colw / 2;
      cairo_set_source_rgb(cr, 0.75, 0.75, 0.75);
      cairo_rectangle(cr, cx - colw * 0.3, Y(r.before), colw * 0.6, B - Y(r.before));
      cairo_fill(cr);
      cairo_set_source_rgb(cr, 0, 0, 0);
      cairo_set_line_width(cr, 3);
      cairo_move_to(cr, cx + colw * 0.15, B);
      cairo_line_to(cr, cx + colw * 0.15, Y(3 * r.sigma));
      cairo_stroke(cr);
      cairo_set_source_rgb(cr, 0.1, 0.3, 0.85);
      cairo_arc(cr, cx - colw * 0.05, Y(r.after), 5, 0, 2 * M_PI);
      cairo_fill(cr);
      cairo_set_source_rgb(cr, 0.2, 0.2, 0.2);
      cairo_set_font_size(cr, 10);
      const std::string id = std::to_string(r.id);
      cairo_move_to(cr, cx - 4, B + 14);
      cairo_show_text(cr, id.c_str());
      x += colw;
    }
    cairo_set_font_size(cr, 11);
    cairo_set_source_rgb(cr, 0, 0, 0);
    cairo_move_to(cr, x0, B + 34);
    cairo_show_text(cr, c.c_str());
    x += gap;
  }
  cairo_surface_write_to_png(surf, out.c_str());
  cairo_destroy(cr);
  cairo_surface_destroy(surf);
  std::printf("%s: %zu case(s), %zu landmark(s)%s\n", out.c_str(), order.size(), columns,
              skipped ? (", " + std::to_string(skipped) + " row(s) skipped").c_str() : "");
  return 0;
}
