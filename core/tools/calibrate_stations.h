// lps_calibrate --input-format cflog: a fixed-transmitter site's stations
// calibrated from Crazyflie logs of a body moved through the volume.
#pragma once

#include <lps/station_calibration.h>

#include <string>
#include <vector>

namespace lps::tools {

struct StationCalibrateArgs {
  std::string config;                // the site (starting values)
  std::vector<std::string> inputs;   // logs
  std::string out_config;            // the calibrated site YAML to write
  int body = -1;
  bool no_gyro = false;
  bool quiet = false;
  StationCalibrationOptions options;
};

// Exit status as lps_calibrate's: 0 calibrated, 1 failed (message), 2 bad input or usage.
int CalibrateStationsTool(const StationCalibrateArgs& a);

}  // namespace lps::tools
