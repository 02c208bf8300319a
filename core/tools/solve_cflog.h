// lps_solve --input-format cflog: a Crazyflie uSD log through the body
// tracker of a fixed-transmitter site, to a body pose CSV.
#pragma once

#include <string>

namespace lps::tools {

struct CflogSolveArgs {
  std::string config;  // a site configuration (geometry: fixed_transmitters)
  std::string input, output;
  int body = -1;        // -1: the site's only body
  bool corrected = false;  // use the firmware's corrected angles (ideal stations)
  bool no_gyro = false;
  bool quiet = false;
};

// Returns the process exit code: 0, 1 when the log was read only in part
// (what was read is solved and written), 2 on a usage or configuration error.
int SolveCflog(const CflogSolveArgs& a);

}  // namespace lps::tools
