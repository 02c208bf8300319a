// The versioned entry point of a solver plugin (a shared library under
// plugins/<name>/, loaded by lps::PluginHost).
//
// A plugin is one file and one registration line:
//
//   LPS_REGISTER_SOLVER(closed_form_3pt, "three-point closed form (wMPS §III-A)", ClosedForm3pt)
//
// where ClosedForm3pt derives from lps::Solver and has
//   static std::unique_ptr<ClosedForm3pt> Create(const lps::SolverOptions&, std::string* error);
// which validates the options (unknown keys included) and returns nullptr with
// a message naming the bad option.
#pragma once

#include <lps/solver.h>

#include <cstdint>
#include <memory>
#include <string>

namespace lps {

inline constexpr uint32_t kSolverAbiVersion = 1;

struct SolverPluginV1 {
  uint32_t abi_version;  // kSolverAbiVersion at build time
  const char* name;
  const char* description;
  // Returns a new solver or nullptr with *error set. Ownership passes to the caller.
  Solver* (*create)(const SolverOptions& options, std::string* error);
};

}  // namespace lps

#define LPS_PLUGIN_ENTRY_SYMBOL "lps_solver_plugin_v1"

#define LPS_REGISTER_SOLVER(NAME, DESCRIPTION, CLASS)                                            \
  extern "C" __attribute__((visibility("default"))) const ::lps::SolverPluginV1* lps_solver_plugin_v1() { \
    static const ::lps::SolverPluginV1 plugin{                                                    \
        ::lps::kSolverAbiVersion, #NAME, DESCRIPTION,                                             \
        [](const ::lps::SolverOptions& o, std::string* e) -> ::lps::Solver* {                     \
          return CLASS::Create(o, e).release();                                                   \
        }};                                                                                       \
    return &plugin;                                                                               \
  }
