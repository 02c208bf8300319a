// Configuration: transmitters (calibration + solver chain), landmark map,
// solver options, tracking, and a free-form `node` section for the DDS node.
//
// Loaded from YAML. Every error names file, line and field; unknown keys are
// errors. See config/lps.yaml for the reference configuration (the wMPS
// paper's hardware, transmitter 1, landmarks 1-6).
#pragma once

#include <lps/calibration.h>
#include <lps/solver_options.h>
#include <lps/survey_monitor.h>
#include <lps/tracker.h>

#include <yaml-cpp/yaml.h>

#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace lps {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Upper bound of TrackingOptions::twist_window (revolutions; 8.5 s at
// 30 rev/s): the pipeline sizes buffers by it.
constexpr int kMaxTwistWindow = 256;

struct TrackingOptions {
  // A previous pose of the same transmitter younger than this seeds the
  // iterative solvers (wMPS eq. 30). 0 disables tracking.
  double max_age_s = 0.2;
  // Revolutions over which the twist (velocity) is fitted for motion models
  // (least-squares line; see Pipeline::TrackedPrior for the measured choice).
  // At most kMaxTwistWindow.
  int twist_window = 3;
  // With a tracked prediction (previous revolution tracked, twist known) run
  // only the chain's last stage (the refinement), seeded by the prediction;
  // the whole chain runs when that stage fails or is flagged. Saves the seed
  // stages' time on every tracked revolution. Off by default.
  bool refine_only_when_tracked = false;
  // Which estimator produces the poses: kTracker (default) tracks the
  // trajectory over revolutions (lps::Tracker, docs/tracking.md) and uses the
  // chain only to (re)start the track; kChain solves every revolution with
  // the chain alone (the options above).
  enum class Estimator { kTracker, kChain };
  Estimator estimator = Estimator::kTracker;
  TrackerOptions tracker;  // `tracking.tracker:` keys of the same names
};

struct TransmitterConfig {
  TransmitterCalibration calib;
  std::vector<std::string> chain;                      // solver names, first stage first
  std::map<std::string, SolverOptions> solver_options;  // per solver name (global defaults merged in)
  int line = 0;                                        // where it was declared
  // Everything its pipeline is built from (ParseConfig: this entry, every
  // section but node: and the other transmitters, the plugin directory),
  // canonically re-emitted: equal fingerprints build equal pipelines from
  // the same plugins. The node keeps a running pipeline, and its tracks,
  // across a reload that leaves its fingerprint unchanged. "" = unknown
  // (built in code): always rebuilt.
  std::string fingerprint;
};

// How well a landmark's coordinates are known (`landmarks[i].survey`,
// `landmarks[i].sigma_mm`): the solvers use every landmark as exact; the
// calibration (lps_calibrate, docs/calibration.md) holds the fixed ones and
// estimates the approximate ones, with a prior of the stated sigma when given.
// survey: unknown: a receiver without coordinates (a new one), located by
// lps_calibrate from a recording; it is not in Config::landmarks, and the
// solvers and the node leave its hits out.
struct LandmarkSurvey {
  enum class Kind { kFixed, kApproximate, kUnknown };
  Kind kind = Kind::kFixed;  // default: surveyed (exact)
  bool has_sigma = false;
  Vec3 sigma = Vec3::Zero();  // metres per axis (sigma_mm: one number or [sx, sy, sz]); only when approximate
  int line = 0;               // where the landmark was declared
};

struct Config {
  std::string path;  // file it came from ("" when built in code)
  std::vector<TransmitterConfig> transmitters;
  LandmarkMap landmarks;
  std::map<int, LandmarkSurvey> landmark_survey;  // one entry per landmark id (unsurveyed ones too)
  std::vector<int> unsurveyed;  // ids of the landmarks with survey: unknown (not in `landmarks`)
  std::string plugin_dir;  // "" = PluginHost::DefaultPluginDir()
  TrackingOptions tracking;
  double residual_flag_factor = 5.0;  // residual RMS above factor*sigma => HIGH_RESIDUAL
  MonitoringOptions monitoring;       // `monitoring:` survey monitoring (lps/survey_monitor.h)
  YAML::Node node;  // the `node:` section, parsed by the DDS node (kept verbatim)

  const TransmitterConfig* FindTransmitter(int id) const {
    for (const auto& t : transmitters)
      if (t.calib.id == id) return &t;
    return nullptr;
  }
};

// Parses and validates. Throws ConfigError("file:line: field: what").
Config LoadConfig(const std::string& path);
Config ParseConfig(const std::string& yaml_text, const std::string& name_for_messages);

// Default configuration file: $LPS_CONFIG if set, else
// <exe dir>/../share/lps/config/lps.yaml, else the source tree's config/lps.yaml.
std::string DefaultConfigPath();

// Directory of the running executable.
std::string ExecutableDir();

}  // namespace lps
