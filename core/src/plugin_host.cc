#include <lps/config.h>
#include <lps/plugin_host.h>

#include <dlfcn.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

namespace lps {

namespace fs = std::filesystem;

std::string PluginHost::DefaultPluginDir() {
  if (const char* env = std::getenv("LPS_PLUGIN_DIR"); env && *env) return env;
  return (fs::path(ExecutableDir()) / ".." / "lib" / "lps" / "plugins").lexically_normal().string();
}

std::vector<std::string> PluginHost::LoadedPaths() const {
  std::vector<std::string> v;
  for (const auto& e : plugins_) v.push_back(std::string(e.plugin->name) + " (" + e.path + ")");
  return v;
}

bool PluginHost::LoadFile(const std::string& path, std::string* error) {
  void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!h) {
    *error = "cannot load plugin " + path + ": " + dlerror();
    return false;
  }
  using Entry = const SolverPluginV1* (*)();
  auto fn = reinterpret_cast<Entry>(dlsym(h, LPS_PLUGIN_ENTRY_SYMBOL));
  if (!fn) {
    *error = "plugin " + path + " has no entry point " LPS_PLUGIN_ENTRY_SYMBOL;
    dlclose(h);
    return false;
  }
  const SolverPluginV1* p = fn();
  if (!p || p->abi_version != kSolverAbiVersion) {
    *error = "plugin " + path + " has ABI version " + (p ? std::to_string(p->abi_version) : std::string("?")) +
             ", host expects " + std::to_string(kSolverAbiVersion);
    dlclose(h);
    return false;
  }
  for (const auto& e : plugins_) {
    if (std::string(e.plugin->name) == p->name) {
      if (e.path == path) return true;  // loaded already
      *error = "plugin " + path + ": solver '" + p->name + "' already provided by " + e.path;
      return false;
    }
  }
  plugins_.push_back({p, path});
  return true;
}

bool PluginHost::LoadDirectory(const std::string& dir, std::string* error) {
  dir_ = dir;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) {
    *error = "plugin directory " + dir + " does not exist (set plugin_dir in the configuration or LPS_PLUGIN_DIR)";
    return false;
  }
  std::vector<std::string> files;
  for (const auto& de : fs::directory_iterator(dir, ec)) {
    const std::string name = de.path().filename().string();
    if (name.rfind("liblps_solver_", 0) == 0 && de.path().extension() == ".so") files.push_back(de.path().string());
  }
  std::sort(files.begin(), files.end());
  bool ok = true;
  for (const auto& f : files) {
    std::string e;
    if (!LoadFile(f, &e)) {
      errors_.push_back(e);
      if (ok) *error = e;
      ok = false;
    }
  }
  if (plugins_.empty() && ok) {
    *error = "no solver plugins (liblps_solver_*.so) in " + dir;
    return false;
  }
  return ok;
}

std::vector<std::string> PluginHost::Available() const {
  std::vector<std::string> v;
  for (const auto& e : plugins_) v.push_back(e.plugin->name);
  std::sort(v.begin(), v.end());
  return v;
}

std::string PluginHost::AvailableList() const {
  std::string s;
  for (const auto& n : Available()) s += (s.empty() ? "" : ", ") + n;
  return s.empty() ? "(none)" : s;
}

const SolverPluginV1* PluginHost::Find(const std::string& name) const {
  for (const auto& e : plugins_)
    if (name == e.plugin->name) return e.plugin;
  return nullptr;
}

std::unique_ptr<Solver> PluginHost::Create(const std::string& name, const SolverOptions& options,
                                           std::string* error) const {
  const SolverPluginV1* p = Find(name);
  if (!p) {
    *error = "unknown solver '" + name + "'; available: " + AvailableList() +
             (dir_.empty() ? "" : " (from " + dir_ + ")");
    return nullptr;
  }
  std::string e;
  std::unique_ptr<Solver> s(p->create(options, &e));
  if (!s) {
    *error = e.empty() ? "solver '" + name + "' could not be created" : e;
    return nullptr;
  }
  return s;
}

}  // namespace lps
