// The output options the lps_*_plot tools share: --out, --title, --width,
// --height (CLI11).
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace lps::plot {

struct PngOptions {
  std::string out;         // PNG file to write
  std::string title;
  int width = 1100, height = 700;
  int min_height = 200;    // smallest --height accepted

  void Add(CLI::App& app, const std::string& title_help = "plot title") {
    app.add_option("--out", out, "PNG file to write");
    app.add_option("--title", title, title_help);
    app.add_option("--width", width, "pixels")->check(CLI::Range(300, 4000));
    app.add_option("--height", height, "pixels")->check(CLI::Range(min_height, 4000));
  }
};

}  // namespace lps::plot
