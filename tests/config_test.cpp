// Configuration loading and validation: every error names file, line and field.
#include "test_util.h"

#include <typeinfo>

namespace lps {
namespace {

const char* kGood = R"(
transmitters:
  - id: 7
    rev_per_s: 30
    planes:
      - {a: 0.0, b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409, c: 0.57245549, d: 0.0027458}
    chain: [closed_form_3pt]
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
)";

std::string ErrorOf(const std::string& yaml) {
  try {
    ParseConfig(yaml, "test.yaml");
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

std::string Replace(std::string s, const std::string& a, const std::string& b) {
  const auto p = s.find(a);
  EXPECT_NE(p, std::string::npos) << a;
  return s.replace(p, a.size(), b);
}

TEST(Config, ReferenceConfigurationIsThePapersHardware) {
  const Config& cfg = test::ReferenceConfig();
  ASSERT_EQ(cfg.transmitters.size(), 1u);
  const auto& cal = cfg.transmitters[0].calib;
  EXPECT_EQ(cal.id, 1);
  EXPECT_NEAR(cal.omega, 60 * kPi, 1e-12);
  EXPECT_NEAR(cal.planes[1].d, 0.0027458, 1e-9);
  EXPECT_NEAR(cal.planes[0].n.norm(), 1.0, 1e-15);
  EXPECT_NEAR(cal.sigma, 2 * kArcsec, 1e-18);
  ASSERT_EQ(cfg.landmarks.size(), 6u);
  for (int id = 1; id <= 6; ++id) EXPECT_NE(cfg.landmarks.Find(id), nullptr);
  EXPECT_NEAR(cfg.landmarks.Find(4)->p.y(), 4.671676, 1e-12);
}

TEST(Config, GoodMinimalConfigParses) {
  const Config cfg = ParseConfig(kGood, "test.yaml");
  EXPECT_EQ(cfg.transmitters[0].calib.id, 7);
  EXPECT_EQ(cfg.transmitters[0].chain, std::vector<std::string>{"closed_form_3pt"});
}

// TransmitterConfig::fingerprint (the node keeps a pipeline whose inputs did
// not change across a reload): comments, layout and the node: section do not
// change it; the transmitter's own entry and the shared sections do.
TEST(Config, FingerprintFollowsWhatBuildsThePipeline) {
  const std::string fp = ParseConfig(kGood, "test.yaml").transmitters[0].fingerprint;
  EXPECT_FALSE(fp.empty());
  const std::string flow = Replace(kGood, "chain: [closed_form_3pt]", "chain:\n      - closed_form_3pt  # block style");
  EXPECT_EQ(ParseConfig("# comment\n" + flow + "node: {log_level: debug}\n", "other.yaml").transmitters[0].fingerprint, fp);
  EXPECT_NE(ParseConfig(Replace(kGood, "rev_per_s: 30", "rev_per_s: 31"), "test.yaml").transmitters[0].fingerprint, fp);
  EXPECT_NE(ParseConfig(Replace(kGood, "y: 0.129120", "y: 0.129121"), "test.yaml").transmitters[0].fingerprint, fp);
  EXPECT_NE(ParseConfig(std::string(kGood) + "tracking: {estimator: chain}\n", "test.yaml").transmitters[0].fingerprint,
            fp);
}

TEST(Config, NormalFarFromUnitLengthNamesPlaneAndLine) {
  const std::string e = ErrorOf(Replace(kGood, "b: -0.79452674", "b: -0.89452674"));
  EXPECT_NE(e.find("test.yaml:6"), std::string::npos) << e;
  EXPECT_NE(e.find("transmitters[0].planes[0]"), std::string::npos) << e;
  EXPECT_NE(e.find("length"), std::string::npos) << e;
}

TEST(Config, NearUnitNormalIsNormalised) {
  const Config cfg = ParseConfig(Replace(kGood, "c: 0.60722917", "c: 0.607229175"), "test.yaml");
  EXPECT_NEAR(cfg.transmitters[0].calib.planes[0].n.norm(), 1.0, 1e-15);
}

TEST(Config, DuplicateLandmarkId) {
  const std::string e = ErrorOf(Replace(kGood, "{id: 2,", "{id: 1,"));
  EXPECT_NE(e.find("landmarks[1].id"), std::string::npos) << e;
  EXPECT_NE(e.find("duplicate landmark id 1"), std::string::npos) << e;
  EXPECT_NE(e.find("test.yaml:11"), std::string::npos) << e;
}

TEST(Config, NonPositiveOmega) {
  const std::string e = ErrorOf(Replace(kGood, "rev_per_s: 30", "rev_per_s: -1"));
  EXPECT_NE(e.find("transmitters[0].rev_per_s"), std::string::npos) << e;
  EXPECT_NE(e.find("> 0"), std::string::npos) << e;
  EXPECT_NE(ErrorOf(Replace(kGood, "rev_per_s: 30", "omega_rad_s: 0")).find("omega_rad_s"), std::string::npos);
}

TEST(Config, MissingField) {
  const std::string e = ErrorOf(Replace(kGood, "    chain: [closed_form_3pt]\n", ""));
  EXPECT_NE(e.find("transmitters[0].chain"), std::string::npos) << e;
  EXPECT_NE(e.find("missing field"), std::string::npos) << e;
  EXPECT_NE(ErrorOf(Replace(kGood, ", z: 0.952740", "")).find("landmarks[0].z: missing field"), std::string::npos);
}

TEST(Config, UnknownKeys) {
  std::string e = ErrorOf(Replace(kGood, "rev_per_s: 30", "rev_per_s: 30\n    sigma_arcsecs: 2"));
  EXPECT_NE(e.find("transmitters[0].sigma_arcsecs"), std::string::npos) << e;
  EXPECT_NE(e.find("unknown key"), std::string::npos) << e;
  EXPECT_NE(e.find("test.yaml:5"), std::string::npos) << e;
  e = ErrorOf(std::string(kGood) + "trackin: {}\n");
  EXPECT_NE(e.find("trackin"), std::string::npos) << e;
}

TEST(Config, BadNumberAndSyntax) {
  std::string e = ErrorOf(Replace(kGood, "x: 6.610839", "x: six"));
  EXPECT_NE(e.find("landmarks[0].x"), std::string::npos) << e;
  EXPECT_NE(e.find("'six'"), std::string::npos) << e;
  e = ErrorOf("transmitters: [\n");
  EXPECT_NE(e.find("YAML syntax error"), std::string::npos) << e;
  e = ErrorOf("");
  EXPECT_NE(e.find("empty"), std::string::npos) << e;
}

TEST(Config, RefineOnlyWhenTrackedIsABoolean) {
  EXPECT_FALSE(ParseConfig(kGood, "test.yaml").tracking.refine_only_when_tracked);
  const Config cfg = ParseConfig(std::string(kGood) + "tracking: {refine_only_when_tracked: true}\n", "test.yaml");
  EXPECT_TRUE(cfg.tracking.refine_only_when_tracked);
  const std::string e = ErrorOf(std::string(kGood) + "tracking: {refine_only_when_tracked: maybe}\n");
  EXPECT_NE(e.find("tracking.refine_only_when_tracked"), std::string::npos) << e;
  EXPECT_NE(e.find("expected true or false, got 'maybe'"), std::string::npos) << e;
}

TEST(Config, SolverOptionsAreMergedAndLocated) {
  const std::string y = std::string(kGood) + "solver_options:\n  closed_form_3pt: {tie_factor: 4}\n";
  const Config cfg = ParseConfig(y, "test.yaml");
  const auto& o = cfg.transmitters[0].solver_options.at("closed_form_3pt");
  EXPECT_EQ(o.values().at("tie_factor"), "4");
  EXPECT_NE(o.where().find("test.yaml:13"), std::string::npos) << o.where();
}

TEST(Config, MissingFileIsNamed) {
  try {
    LoadConfig("/nonexistent/lps.yaml");
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/lps.yaml"), std::string::npos);
  }
}

// No configuration, however malformed, escapes as anything but a
// ConfigError naming the file (and the line and field where known). Each row
// crashed a node before (an uncaught YAML::TypedBadConversion, bad_alloc).
TEST(Config, MalformedConfigurationsAreConfigErrorsNeverOtherExceptions) {
  const std::string g = kGood;
  struct Row {
    const char* what;
    std::string yaml;
    const char* field;  // expected in the message ("" = just the file)
  };
  const std::vector<Row> rows = {
      {"map as a top-level key", "{a: 1}: 2\n" + g, "(top level)"},
      {"sequence as a key", Replace(g, "landmarks:", "[x, y]: 1\nlandmarks:"), "(top level)"},
      {"null key", Replace(g, "landmarks:", "~: 1\nlandmarks:"), ""},
      {"map key in a transmitter", Replace(g, "    rev_per_s: 30", "    rev_per_s: 30\n    {k: v}: 1"),
       "transmitters[0]"},
      {"map key in a landmark", Replace(g, "{id: 2, x", "{[1]: 2, id: 2, x"), "landmarks[1]"},
      {"map key in solver options", "solver_options:\n  {a: b}: {x: 1}\n" + g, "solver_options"},
      {"map key in a solver's options", "solver_options:\n  ml_refine: {[1, 2]: 3}\n" + g,
       "solver_options.ml_refine"},
      {"huge twist_window", "tracking: {twist_window: 2000000000}\n" + g, "tracking.twist_window"},
      {"twist_window beyond int", "tracking: {twist_window: 99999999999999}\n" + g, "tracking.twist_window"},
      {"twist_window a map", "tracking: {twist_window: {a: 1}}\n" + g, "tracking.twist_window"},
      {"tracking a scalar", "tracking: 5\n" + g, "tracking"},
      {"id a list", Replace(g, "id: 7", "id: [7]"), "transmitters[0].id"},
      {"id beyond int", Replace(g, "id: 7", "id: 99999999999"), "transmitters[0].id"},
      {"planes a map", Replace(g, "    planes:\n", "    planes: {a: 1}\n    xplanes:\n"), ""},
      {"landmarks a scalar", "landmarks: 5\ntransmitters: 5\n", "landmarks"},
      {"root a scalar", "5\n", "(top level)"},
      {"root a list", "[1, 2]\n", "(top level)"},
      {"plugin_dir a map", "plugin_dir: {a: 1}\n" + g, "plugin_dir"},
      {"node a scalar (kept verbatim for the node)", "node: 5\n" + g, "!ok"},
      {"chain of maps", Replace(g, "chain: [closed_form_3pt]", "chain: [{a: 1}]"), "transmitters[0].chain[0]"},
      {"deep nesting", std::string(5000, '[') + std::string(5000, ']') + "\n", ""},
      {"anchors and merge keys", "a: &x {b: 1}\n<<: *x\n" + g, ""},
      {"binary junk", std::string("\x01\x02\xff\xfe: \x80\n", 9) + g, ""},
      {"tab indentation", "transmitters:\n\t- id: 1\n", ""},
  };
  for (const auto& r : rows) {
    std::string what;
    try {
      ParseConfig(r.yaml, "bad.yaml");
      what = "!ok";
    } catch (const ConfigError& e) {
      what = e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << r.what << ": escaped as " << typeid(e).name() << ": " << e.what();
      continue;
    }
    if (std::string(r.field) == "!ok") {
      EXPECT_EQ(what, "!ok") << r.what;
      continue;
    }
    EXPECT_NE(what, "!ok") << r.what << ": accepted";
    EXPECT_EQ(what.rfind("bad.yaml", 0), 0u) << r.what << ": " << what;
    EXPECT_NE(what.find(r.field), std::string::npos) << r.what << ": " << what;
  }
}

TEST(Config, TwistWindowIsBounded) {
  const std::string g = kGood;
  EXPECT_EQ(ParseConfig("tracking: {twist_window: " + std::to_string(kMaxTwistWindow) + "}\n" + g, "t.yaml")
                .tracking.twist_window,
            kMaxTwistWindow);
  const std::string e = ErrorOf("tracking: {twist_window: " + std::to_string(kMaxTwistWindow + 1) + "}\n" + g);
  EXPECT_NE(e.find("test.yaml:1: tracking.twist_window: must be in [2, " + std::to_string(kMaxTwistWindow) + "]"),
            std::string::npos)
      << e;
}

TEST(PluginHost, UnknownSolverListsAvailable) {
  std::string e;
  EXPECT_FALSE(test::Plugins().Create("closed_form_4pt", SolverOptions("closed_form_4pt"), &e));
  EXPECT_NE(e.find("unknown solver 'closed_form_4pt'"), std::string::npos) << e;
  EXPECT_NE(e.find("closed_form_3pt"), std::string::npos) << e;
  PluginHost empty;
  EXPECT_FALSE(empty.LoadDirectory("/nonexistent/plugins", &e));
  EXPECT_NE(e.find("/nonexistent/plugins"), std::string::npos) << e;
}

TEST(PluginHost, ListsAndDescribesPlugins) {
  const auto names = test::Plugins().Available();
  EXPECT_NE(std::find(names.begin(), names.end(), "closed_form_3pt"), names.end());
  const SolverPlugin* p = test::Plugins().Find("closed_form_3pt");
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->abi_version, kSolverAbiVersion);
  EXPECT_NE(std::string(p->description).find("wMPS"), std::string::npos);
}

TEST(Pipeline, UnknownSolverInChainIsAnError) {
  Config cfg = test::ReferenceConfig();
  cfg.transmitters[0].chain = {"closed_form_3pt", "nope"};
  std::string e;
  EXPECT_FALSE(Pipeline::Create(test::Plugins(), cfg.transmitters[0], cfg, &e));
  EXPECT_NE(e.find("transmitter 1"), std::string::npos) << e;
  EXPECT_NE(e.find("'nope'"), std::string::npos) << e;
}

}  // namespace
}  // namespace lps
