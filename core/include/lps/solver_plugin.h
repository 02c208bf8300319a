// The versioned entry point of a solver plugin (a shared library under
// plugins/<name>/, or built out of tree against the installed package
// find_package(lps); loaded by lps::PluginHost).
//
// A plugin is one file and one registration line:
//
//   LPS_REGISTER_SOLVER(closed_form_3pt, "three-point closed form (wMPS §III-A)", ClosedForm3pt,
//                       .min_receivers = 3)
//
// where ClosedForm3pt derives from lps::Solver and has
//   static std::unique_ptr<ClosedForm3pt> Create(const lps::SolverOptions&, std::string* error);
// which validates the options (unknown keys included) and returns nullptr with
// a message naming the bad option. The arguments after the class are the
// designated initializers of the solver's needs (lps::SolverNeeds below);
// none means the defaults.
//
// ABI. The host and the plugin exchange C++ objects (SolverOptions with a
// std::map of std::string, SolveInput/SolveResult with Eigen members, a class
// with a vtable), so a plugin must be built with the same toolchain and the
// same lps headers as the host. The descriptor carries what that takes, all
// evaluated when the plugin is compiled (constants baked into the plugin, never
// a call into the host): the plugin ABI version, the compiler, the C++
// standard library (and its dual-ABI and debug-mode switches), the Eigen
// version and its static alignment, and sizeof/alignof of every type that
// crosses the boundary. PluginHost refuses a plugin that differs in any of
// them (see PluginHost::CheckBuild), naming what differs. Informational only
// (not compared): the compiler's minor/patch version, __cplusplus and the
// libstdc++ date stamp.
//
// Entry point: extern "C" const lps::SolverPlugin* lps_solver_plugin(). Its
// first field, abi_version (uint32_t at offset 0), is read before anything
// else and keeps that place in every ABI version. ABI 1 plugins exported
// lps_solver_plugin_v1 instead; the host recognises that symbol and asks for a
// rebuild.
#pragma once

#include <lps/calibration.h>
#include <lps/solver.h>
#include <lps/solver_options.h>
#include <lps/status.h>
#include <lps/types.h>

#include <Eigen/Core>

#include <cstdint>
#include <memory>
#include <string>

namespace lps {

// 2: SolverPlugin (needs, build information, type layouts); entry point
// renamed lps_solver_plugin.
inline constexpr uint32_t kSolverAbiVersion = 2;

// What a solver needs from its input; declared by the plugin, read by the host
// (PluginHost::Needs), lps_solve --list-solvers and the benchmarks.
struct SolverNeeds {
  // Needs SolveInput::prior (a previous chain stage or the tracked pose); without
  // one it returns INVALID_INPUT. Such a solver cannot be a chain's only stage.
  bool needs_prior = false;
  // Assumes the spin axis vertical at a known height and estimates (x, y,
  // heading) only: pitch = roll = 0 by assumption.
  bool planar_only = false;
  // Fewer observations give INSUFFICIENT_RECEIVERS.
  int32_t min_receivers = 3;
};

// sizeof/alignof of one type that crosses the boundary, at the plugin's build.
struct PluginTypeLayout {
  const char* name;
  uint32_t size;
  uint32_t align;
};

// The toolchain a plugin (or the host) was built with.
struct PluginBuildInfo {
  const char* compiler_id;      // "gcc", "clang", "unknown"
  uint32_t compiler_major;      // compared
  uint32_t compiler_version;    // major * 10000 + minor * 100 + patch (informational)
  const char* stdlib;           // "libstdc++", "libc++", "unknown"
  uint32_t stdlib_version;      // _GLIBCXX_RELEASE or _LIBCPP_VERSION (compared)
  uint32_t stdlib_date;         // __GLIBCXX__ (informational)
  int32_t cxx11_abi;            // _GLIBCXX_USE_CXX11_ABI (-1 if not libstdc++)
  int32_t stdlib_debug;         // _GLIBCXX_DEBUG defined (changes container layouts)
  uint32_t eigen_version;       // EIGEN_WORLD_VERSION * 10000 + MAJOR * 100 + MINOR
  uint32_t eigen_max_static_align;  // EIGEN_MAX_STATIC_ALIGN_BYTES
  uint32_t cplusplus;           // __cplusplus (informational)
  const PluginTypeLayout* layouts;
  uint32_t num_layouts;
};

struct SolverPlugin {
  uint32_t abi_version;      // kSolverAbiVersion at build time; offset 0 in every ABI version
  uint32_t descriptor_size;  // sizeof(SolverPlugin) at build time
  const char* name;
  const char* description;
  SolverNeeds needs;
  PluginBuildInfo build;
  // Returns a new solver or nullptr with *error set. Ownership passes to the
  // caller. May throw (the host catches it); Solve should not, but the host
  // guards it too (GuardedSolver in plugin_host.h).
  Solver* (*create)(const SolverOptions& options, std::string* error);
};

// This translation unit's build, as constants of internal linkage (each
// plugin and the host get their own values; nothing is resolved at load time).
namespace plugin_abi {

constexpr PluginTypeLayout kLayouts[] = {
#define LPS_PLUGIN_LAYOUT_(T, LABEL) {LABEL, static_cast<uint32_t>(sizeof(T)), static_cast<uint32_t>(alignof(T))}
    LPS_PLUGIN_LAYOUT_(::lps::SolverPlugin, "lps::SolverPlugin"),
    LPS_PLUGIN_LAYOUT_(::lps::SolveInput, "lps::SolveInput"),
    LPS_PLUGIN_LAYOUT_(::lps::SolveResult, "lps::SolveResult"),
    LPS_PLUGIN_LAYOUT_(::lps::Observation, "lps::Observation"),
    LPS_PLUGIN_LAYOUT_(::lps::Pose, "lps::Pose"),
    LPS_PLUGIN_LAYOUT_(::lps::Twist, "lps::Twist"),
    LPS_PLUGIN_LAYOUT_(::lps::SolverOptions, "lps::SolverOptions"),
    LPS_PLUGIN_LAYOUT_(::lps::TransmitterCalibration, "lps::TransmitterCalibration"),
    LPS_PLUGIN_LAYOUT_(::lps::LandmarkMap, "lps::LandmarkMap"),
    LPS_PLUGIN_LAYOUT_(::lps::Landmark, "lps::Landmark"),
    LPS_PLUGIN_LAYOUT_(::lps::SolveStatus, "lps::SolveStatus"),
    LPS_PLUGIN_LAYOUT_(::lps::Solver, "lps::Solver"),
    LPS_PLUGIN_LAYOUT_(::lps::Vec3, "lps::Vec3"),
    LPS_PLUGIN_LAYOUT_(::lps::Mat3, "lps::Mat3"),
    LPS_PLUGIN_LAYOUT_(::lps::Mat6, "lps::Mat6"),
    LPS_PLUGIN_LAYOUT_(std::string, "std::string"),
    LPS_PLUGIN_LAYOUT_(std::unique_ptr<::lps::Solver>, "std::unique_ptr<lps::Solver>"),
#undef LPS_PLUGIN_LAYOUT_
};

#if defined(__clang__)
constexpr const char* kCompilerId = "clang";
constexpr uint32_t kCompilerMajor = __clang_major__;
constexpr uint32_t kCompilerVersion = __clang_major__ * 10000 + __clang_minor__ * 100 + __clang_patchlevel__;
#elif defined(__GNUC__)
constexpr const char* kCompilerId = "gcc";
constexpr uint32_t kCompilerMajor = __GNUC__;
constexpr uint32_t kCompilerVersion = __GNUC__ * 10000 + __GNUC_MINOR__ * 100 + __GNUC_PATCHLEVEL__;
#else
constexpr const char* kCompilerId = "unknown";
constexpr uint32_t kCompilerMajor = 0;
constexpr uint32_t kCompilerVersion = 0;
#endif

#if defined(_GLIBCXX_RELEASE)
constexpr const char* kStdlib = "libstdc++";
constexpr uint32_t kStdlibVersion = _GLIBCXX_RELEASE;
constexpr uint32_t kStdlibDate = __GLIBCXX__;
constexpr int32_t kCxx11Abi = _GLIBCXX_USE_CXX11_ABI;
#elif defined(_LIBCPP_VERSION)
constexpr const char* kStdlib = "libc++";
constexpr uint32_t kStdlibVersion = _LIBCPP_VERSION;
constexpr uint32_t kStdlibDate = 0;
constexpr int32_t kCxx11Abi = -1;
#else
constexpr const char* kStdlib = "unknown";
constexpr uint32_t kStdlibVersion = 0;
constexpr uint32_t kStdlibDate = 0;
constexpr int32_t kCxx11Abi = -1;
#endif

#if defined(_GLIBCXX_DEBUG)
constexpr int32_t kStdlibDebug = 1;
#else
constexpr int32_t kStdlibDebug = 0;
#endif

constexpr PluginBuildInfo kThisBuild = {
    kCompilerId,
    kCompilerMajor,
    kCompilerVersion,
    kStdlib,
    kStdlibVersion,
    kStdlibDate,
    kCxx11Abi,
    kStdlibDebug,
    EIGEN_WORLD_VERSION * 10000 + EIGEN_MAJOR_VERSION * 100 + EIGEN_MINOR_VERSION,
    EIGEN_MAX_STATIC_ALIGN_BYTES,
    static_cast<uint32_t>(__cplusplus),
    kLayouts,
    static_cast<uint32_t>(sizeof(kLayouts) / sizeof(kLayouts[0])),
};

}  // namespace plugin_abi
}  // namespace lps

#define LPS_PLUGIN_ENTRY_SYMBOL "lps_solver_plugin"
#define LPS_PLUGIN_ENTRY_SYMBOL_V1 "lps_solver_plugin_v1"  // ABI 1, recognised only to be refused

// LPS_REGISTER_SOLVER(NAME, DESCRIPTION, CLASS, needs...): `needs` are
// designated initializers of lps::SolverNeeds, e.g. `.needs_prior = true,
// .min_receivers = 3`; none for the defaults.
#define LPS_REGISTER_SOLVER(NAME, DESCRIPTION, CLASS, ...)                                                  \
  extern "C" __attribute__((visibility("default"))) const ::lps::SolverPlugin* lps_solver_plugin() {       \
    static const ::lps::SolverPlugin plugin{                                                                \
        ::lps::kSolverAbiVersion,                                                                           \
        static_cast<uint32_t>(sizeof(::lps::SolverPlugin)),                                                 \
        #NAME,                                                                                              \
        DESCRIPTION,                                                                                        \
        ::lps::SolverNeeds{__VA_ARGS__},                                                                    \
        ::lps::plugin_abi::kThisBuild,                                                                      \
        [](const ::lps::SolverOptions& o, std::string* e) -> ::lps::Solver* { return CLASS::Create(o, e).release(); }}; \
    return &plugin;                                                                                         \
  }
