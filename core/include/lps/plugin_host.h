// Loads solver plugins (liblps_solver_<name>.so) from a directory and creates
// solvers by name. Adding a solver never requires editing the host.
//
// Set-up code: may be called at start-up or on reload, not on the hot path.
// Loaded libraries stay loaded for the life of the process.
//
// The boundary:
//  - A plugin is accepted only if its descriptor matches the host's build:
//    ABI version, compiler, standard library, Eigen, and the layouts of the
//    types that cross the boundary (solver_plugin.h). A mismatch refuses the
//    plugin with a message naming every field that differs.
//  - Every solver handed out is a GuardedSolver: an exception thrown by the
//    plugin's Solve becomes SolveStatus::INTERNAL_ERROR with its message and is
//    counted; an exception from the plugin's create becomes an error of
//    Create. The counts are readable per solver, per host and per process.
#pragma once

#include <lps/solver_plugin.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace lps {

// Exception counters of one plugin, shared by the host and its solvers (so a
// solver may outlive the host that created it).
struct PluginExceptionCounters {
  std::atomic<uint64_t> solve{0};   // exceptions out of Solve
  std::atomic<uint64_t> create{0};  // exceptions out of create
};

// A plugin's solver behind the host's exception guard. Solve never throws:
// an exception from the plugin's Solve gives status INTERNAL_ERROR, message
// "solver '<name>' threw: <what()>", no covariance and no twist, and counts
// one (here, in the plugin's counters and in the process-wide count). The
// solver stays usable for the next call. No cost on the normal path beyond
// one indirect call (zero-cost exception handling).
class GuardedSolver final : public Solver {
 public:
  GuardedSolver(std::unique_ptr<Solver> inner, std::shared_ptr<PluginExceptionCounters> counters);
  const char* name() const override { return inner_->name(); }
  SolveStatus Solve(const SolveInput& in, SolveResult* out) noexcept override;
 private:
  // Counts the exception and sets INTERNAL_ERROR with a message naming it (`what` may be null).
  SolveStatus Fail(const char* what, SolveResult* out) noexcept;

 public:

  uint64_t exceptions() const { return exceptions_.load(std::memory_order_relaxed); }
  Solver* inner() const { return inner_.get(); }

 private:
  std::unique_ptr<Solver> inner_;
  std::shared_ptr<PluginExceptionCounters> counters_;
  std::atomic<uint64_t> exceptions_{0};
};

class PluginHost {
 public:
  // Default directory: $LPS_PLUGIN_DIR if set, else <dir of the running
  // executable>/../lib/lps/plugins (the same relative layout in the build
  // tree and in an install).
  static std::string DefaultPluginDir();

  // Loads every liblps_solver_*.so in `dir`. Returns false with a message if
  // the directory cannot be read or a library is broken or refused (other
  // plugins are still loaded; see errors()).
  bool LoadDirectory(const std::string& dir, std::string* error);
  // Loads one library file; false with a message if it cannot be loaded, has no
  // entry point, or its descriptor does not match this build (CheckBuild).
  bool LoadFile(const std::string& path, std::string* error);

  // Compares a plugin's descriptor with the host's build. Returns "" when
  // they match, else "; "-separated differences, e.g.
  // "sizeof(std::string) 8, host 32; _GLIBCXX_USE_CXX11_ABI 0, host 1".
  // Reads only abi_version when that differs.
  static std::string CheckBuild(const SolverPlugin& plugin);
  // "gcc 12.2.0, libstdc++ 12 (cxx11 ABI 1), Eigen 3.4.0, C++ 202002".
  static std::string DescribeBuild(const PluginBuildInfo& build);

  std::vector<std::string> Available() const;  // sorted names
  std::string AvailableList() const;           // "a, b, c" or "(none)"
  const SolverPlugin* Find(const std::string& name) const;
  // The solver's declared needs; nullptr if unknown.
  const SolverNeeds* Needs(const std::string& name) const;
  // "needs a prior, planar only, >= 3 receivers" (or "", unknown name).
  std::string NeedsString(const std::string& name) const;
  // The file a solver was loaded from ("" if unknown).
  std::string PathOf(const std::string& name) const;
  const std::vector<std::string>& errors() const { return errors_; }
  // "name (path)" of every plugin loaded, for the log.
  std::vector<std::string> LoadedPaths() const;
  const std::string& directory() const { return dir_; }

  // Unknown name: nullptr and an error listing the available solvers. The
  // solver is a GuardedSolver; an exception from the plugin's create is
  // caught, counted and returned as an error.
  std::unique_ptr<Solver> Create(const std::string& name, const SolverOptions& options, std::string* error) const;

  // Exceptions caught from this host's plugins (Solve and create), in total or
  // for one solver name.
  uint64_t exceptions() const;
  uint64_t exceptions(const std::string& name) const;
  // Exceptions caught by every GuardedSolver and host of the process.
  static uint64_t ProcessExceptions();

 private:
  struct Entry {
    const SolverPlugin* plugin;
    std::string path;
    std::shared_ptr<PluginExceptionCounters> counters;
  };
  // Opens `path` and returns its descriptor, or nullptr with *error.
  static const SolverPlugin* OpenDescriptor(const std::string& path, std::string* error);
  const Entry* FindEntry(const std::string& name) const;

  std::vector<Entry> plugins_;
  std::vector<std::string> errors_;
  std::string dir_;
};

std::string NeedsString(const SolverNeeds& needs);

}  // namespace lps
