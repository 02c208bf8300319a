// Loads solver plugins (liblps_solver_<name>.so) from a directory and creates
// solvers by name. Adding a solver never requires editing the host.
//
// Set-up code: may be called at start-up or on reload, not on the hot path.
// Loaded libraries stay loaded for the life of the process.
#pragma once

#include <lps/solver_plugin.h>

#include <memory>
#include <string>
#include <vector>

namespace lps {

class PluginHost {
 public:
  // Default directory: $LPS_PLUGIN_DIR if set, else <dir of the running
  // executable>/../lib/lps/plugins (the same relative layout in the build
  // tree and in an install).
  static std::string DefaultPluginDir();

  // Loads every liblps_solver_*.so in `dir`. Returns false with a message if
  // the directory cannot be read or a library is broken (other plugins are
  // still loaded; see errors()).
  bool LoadDirectory(const std::string& dir, std::string* error);
  // Loads one library file.
  bool LoadFile(const std::string& path, std::string* error);

  std::vector<std::string> Available() const;  // sorted names
  std::string AvailableList() const;           // "a, b, c" or "(none)"
  const SolverPluginV1* Find(const std::string& name) const;
  const std::vector<std::string>& errors() const { return errors_; }
  // "name (path)" of every plugin loaded, for the log.
  std::vector<std::string> LoadedPaths() const;
  const std::string& directory() const { return dir_; }

  // Unknown name: nullptr and an error listing the available solvers.
  std::unique_ptr<Solver> Create(const std::string& name, const SolverOptions& options, std::string* error) const;

 private:
  struct Entry {
    const SolverPluginV1* plugin;
    std::string path;
  };
  std::vector<Entry> plugins_;
  std::vector<std::string> errors_;
  std::string dir_;
};

}  // namespace lps
