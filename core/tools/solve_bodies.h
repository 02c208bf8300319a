// lps_solve for a site of fixed transmitters and tracked bodies
// (docs/bodies.md): a Crazyflie uSD log (--input-format cflog) or an angle
// CSV (--input-format angles) through the body tracker, to a body pose CSV.
#pragma once

#include <string>

namespace lps::tools {

struct BodySolveArgs {
  std::string format;  // "cflog" or "angles"
  std::string config;  // a site configuration (geometry: fixed_transmitters)
  std::string input, output;
  std::string write_angles;  // cflog: also write the hits as an angle CSV
  int body = -1;             // -1: the site's only body
  bool corrected = false;    // cflog: the firmware's corrected angles (ideal stations)
  bool no_gyro = false;
  bool quiet = false;
};

// Returns the process exit code: 0; 1 when the input was read only in part
// or rows were skipped (what was read is solved and written); 2 on a usage,
// configuration or file error.
int SolveBodies(const BodySolveArgs& a);

}  // namespace lps::tools
