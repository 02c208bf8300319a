#include <lps/config.h>
#include <lps/plugin_host.h>

#include <dlfcn.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>

namespace lps {

namespace fs = std::filesystem;

namespace {

std::atomic<uint64_t> g_process_exceptions{0};

std::string Version3(uint32_t v) {
  return std::to_string(v / 10000) + "." + std::to_string(v / 100 % 100) + "." + std::to_string(v % 100);
}

}  // namespace

// ---------------------------------------------------------------- GuardedSolver

GuardedSolver::GuardedSolver(std::unique_ptr<Solver> inner, std::shared_ptr<PluginExceptionCounters> counters)
    : inner_(std::move(inner)), counters_(std::move(counters)) {}

SolveStatus GuardedSolver::Solve(const SolveInput& in, SolveResult* out) noexcept {
  // The message is built inside the handler: the exception object (and the
  // string its what() points to) is destroyed when the handler ends (ASan
  // found the read after that).
  try {
    return inner_->Solve(in, out);
  } catch (const std::exception& e) {
    return Fail(e.what(), out);
  } catch (...) {
    return Fail(nullptr, out);
  }
}

SolveStatus GuardedSolver::Fail(const char* what, SolveResult* out) noexcept {
  exceptions_.fetch_add(1, std::memory_order_relaxed);
  if (counters_) counters_->solve.fetch_add(1, std::memory_order_relaxed);
  g_process_exceptions.fetch_add(1, std::memory_order_relaxed);
  out->status = SolveStatus::INTERNAL_ERROR;
  out->has_covariance = false;
  out->has_twist = false;
  try {  // building the message may itself throw (bad_alloc): keep the status
    out->message = std::string("solver '") + inner_->name() + "' threw: " +
                   (what ? what : "an exception not derived from std::exception");
  } catch (...) {
    out->message.clear();
  }
  return out->status;
}

// ---------------------------------------------------------------- loading

std::string PluginHost::DefaultPluginDir() {
  if (const char* env = std::getenv("LPS_PLUGIN_DIR"); env && *env) return env;
  return (fs::path(ExecutableDir()) / ".." / "lib" / "lps" / "plugins").lexically_normal().string();
}

std::vector<std::string> PluginHost::LoadedPaths() const {
  std::vector<std::string> v;
  for (const auto& e : plugins_) v.push_back(std::string(e.plugin->name) + " (" + e.path + ")");
  return v;
}

const SolverPlugin* PluginHost::OpenDescriptor(const std::string& path, std::string* error) {
  void* h = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!h) {
    *error = "cannot load plugin " + path + ": " + dlerror();
    return nullptr;
  }
  using EntryFn = const SolverPlugin* (*)();
  auto fn = reinterpret_cast<EntryFn>(dlsym(h, LPS_PLUGIN_ENTRY_SYMBOL));
  if (!fn) {
    if (dlsym(h, LPS_PLUGIN_ENTRY_SYMBOL_V1)) {
      *error = "plugin " + path + " was built for plugin ABI 1 (entry point " LPS_PLUGIN_ENTRY_SYMBOL_V1
               "), host expects ABI " + std::to_string(kSolverAbiVersion) + ": rebuild it against this lps";
    } else {
      *error = "plugin " + path + " has no entry point " LPS_PLUGIN_ENTRY_SYMBOL;
    }
    dlclose(h);
    return nullptr;
  }
  const SolverPlugin* p = fn();
  if (!p) {
    *error = "plugin " + path + ": entry point " LPS_PLUGIN_ENTRY_SYMBOL " returned null";
    dlclose(h);
    return nullptr;
  }
  if (const std::string diff = CheckBuild(*p); !diff.empty()) {
    *error = "plugin " + path + " refused, built against other types or another toolchain: " + diff;
    // Not dlclose'd: the library's static destructors were built elsewhere too;
    // leaving it mapped is the safer choice (set-up only, one per refused file).
    return nullptr;
  }
  return p;
}

bool PluginHost::LoadFile(const std::string& path, std::string* error) {
  const SolverPlugin* p = OpenDescriptor(path, error);
  if (!p) return false;
  for (const auto& e : plugins_) {
    if (std::string(e.plugin->name) == p->name) {
      if (e.path == path) return true;  // loaded already
      *error = "plugin " + path + ": solver '" + p->name + "' already provided by " + e.path;
      return false;
    }
  }
  plugins_.push_back({p, path, std::make_shared<PluginExceptionCounters>()});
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

// ---------------------------------------------------------------- ABI check

std::string PluginHost::CheckBuild(const SolverPlugin& p) {
  if (p.abi_version != kSolverAbiVersion)
    return "plugin ABI version " + std::to_string(p.abi_version) + ", host " + std::to_string(kSolverAbiVersion);
  if (p.descriptor_size != sizeof(SolverPlugin))
    return "descriptor size " + std::to_string(p.descriptor_size) + ", host " + std::to_string(sizeof(SolverPlugin));
  const PluginBuildInfo& b = p.build;
  const PluginBuildInfo& h = plugin_abi::kThisBuild;
  std::string diff;
  auto add = [&diff](const std::string& s) { diff += (diff.empty() ? "" : "; ") + s; };
  auto str = [](const char* s) { return std::string(s ? s : "(null)"); };
  if (str(b.compiler_id) != str(h.compiler_id) || b.compiler_major != h.compiler_major)
    add("compiler " + str(b.compiler_id) + " " + Version3(b.compiler_version) + ", host " + str(h.compiler_id) +
        " " + Version3(h.compiler_version));
  if (str(b.stdlib) != str(h.stdlib) || b.stdlib_version != h.stdlib_version)
    add("standard library " + str(b.stdlib) + " " + std::to_string(b.stdlib_version) + ", host " + str(h.stdlib) +
        " " + std::to_string(h.stdlib_version));
  if (b.cxx11_abi != h.cxx11_abi)
    add("_GLIBCXX_USE_CXX11_ABI " + std::to_string(b.cxx11_abi) + ", host " + std::to_string(h.cxx11_abi));
  if (b.stdlib_debug != h.stdlib_debug)
    add("_GLIBCXX_DEBUG " + std::to_string(b.stdlib_debug) + ", host " + std::to_string(h.stdlib_debug));
  if (b.eigen_version != h.eigen_version)
    add("Eigen " + Version3(b.eigen_version) + ", host " + Version3(h.eigen_version));
  if (b.eigen_max_static_align != h.eigen_max_static_align)
    add("EIGEN_MAX_STATIC_ALIGN_BYTES " + std::to_string(b.eigen_max_static_align) + ", host " +
        std::to_string(h.eigen_max_static_align));
  for (uint32_t i = 0; i < h.num_layouts; ++i) {
    const PluginTypeLayout& ht = h.layouts[i];
    const PluginTypeLayout* pt = nullptr;
    for (uint32_t j = 0; j < b.num_layouts && b.layouts; ++j)
      if (b.layouts[j].name && std::strcmp(b.layouts[j].name, ht.name) == 0) pt = &b.layouts[j];
    if (!pt) {
      add(std::string("no layout of ") + ht.name);
      continue;
    }
    if (pt->size != ht.size)
      add(std::string("sizeof(") + ht.name + ") " + std::to_string(pt->size) + ", host " + std::to_string(ht.size));
    if (pt->align != ht.align)
      add(std::string("alignof(") + ht.name + ") " + std::to_string(pt->align) + ", host " +
          std::to_string(ht.align));
  }
  return diff;
}

std::string PluginHost::DescribeBuild(const PluginBuildInfo& b) {
  std::string s = std::string(b.compiler_id ? b.compiler_id : "?") + " " + Version3(b.compiler_version) + ", " +
                  (b.stdlib ? b.stdlib : "?") + " " + std::to_string(b.stdlib_version);
  if (b.cxx11_abi >= 0) s += " (cxx11 ABI " + std::to_string(b.cxx11_abi) + ")";
  s += ", Eigen " + Version3(b.eigen_version) + ", C++ " + std::to_string(b.cplusplus);
  return s;
}

// ---------------------------------------------------------------- queries

std::string NeedsString(const SolverNeeds& n) {
  std::string s;
  if (n.needs_prior) s += "needs a prior, ";
  if (n.planar_only) s += "planar only, ";
  s += ">= " + std::to_string(n.min_receivers) + " receivers";
  return s;
}

const PluginHost::Entry* PluginHost::FindEntry(const std::string& name) const {
  for (const auto& e : plugins_)
    if (name == e.plugin->name) return &e;
  return nullptr;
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

const SolverPlugin* PluginHost::Find(const std::string& name) const {
  const Entry* e = FindEntry(name);
  return e ? e->plugin : nullptr;
}

const SolverNeeds* PluginHost::Needs(const std::string& name) const {
  const Entry* e = FindEntry(name);
  return e ? &e->plugin->needs : nullptr;
}

std::string PluginHost::NeedsString(const std::string& name) const {
  const SolverNeeds* n = Needs(name);
  return n ? lps::NeedsString(*n) : std::string();
}

std::string PluginHost::PathOf(const std::string& name) const {
  const Entry* e = FindEntry(name);
  return e ? e->path : std::string();
}

uint64_t PluginHost::exceptions() const {
  uint64_t n = 0;
  for (const auto& e : plugins_) n += e.counters->solve.load() + e.counters->create.load();
  return n;
}

uint64_t PluginHost::exceptions(const std::string& name) const {
  const Entry* e = FindEntry(name);
  return e ? e->counters->solve.load() + e->counters->create.load() : 0;
}

uint64_t PluginHost::ProcessExceptions() { return g_process_exceptions.load(); }

// ---------------------------------------------------------------- creating

std::unique_ptr<Solver> PluginHost::Create(const std::string& name, const SolverOptions& options,
                                           std::string* error) const {
  const Entry* entry = FindEntry(name);
  if (!entry) {
    *error = "unknown solver '" + name + "'; available: " + AvailableList() +
             (dir_.empty() ? "" : " (from " + dir_ + ")");
    return nullptr;
  }
  std::string e;
  std::unique_ptr<Solver> s;
  bool threw = true;
  try {
    s.reset(entry->plugin->create(options, &e));
    threw = false;
  } catch (const std::exception& x) {
    e = "solver '" + name + "' threw while being created: " + x.what();
  } catch (...) {
    e = "solver '" + name + "' threw while being created: an exception not derived from std::exception";
  }
  if (threw) {
    entry->counters->create.fetch_add(1);
    g_process_exceptions.fetch_add(1);
  }
  if (!s) {
    *error = e.empty() ? "solver '" + name + "' could not be created" : e;
    return nullptr;
  }
  return std::make_unique<GuardedSolver>(std::move(s), entry->counters);
}

}  // namespace lps
