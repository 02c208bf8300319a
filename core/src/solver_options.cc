#include <lps/solver_options.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace lps {

std::string SolverOptions::Describe(const std::string& key) const {
  std::string s = "solver '" + solver_ + "' option '" + key + "'";
  if (!where_.empty()) s = where_ + ": " + s;
  return s;
}

const std::string* SolverOptions::Find(const std::string& key) const {
  auto it = values_.find(key);
  if (it == values_.end()) return nullptr;
  used_.insert(key);
  return &it->second;
}

bool SolverOptions::Get(const std::string& key, double* out, std::string* error) const {
  const std::string* v = Find(key);
  if (!v) return true;
  char* end = nullptr;
  errno = 0;
  const double d = std::strtod(v->c_str(), &end);
  if (v->empty() || *end != '\0' || errno == ERANGE || !std::isfinite(d)) {
    if (error) *error = Describe(key) + ": expected a finite number, got '" + *v + "'";
    return false;
  }
  *out = d;
  return true;
}

bool SolverOptions::Get(const std::string& key, int* out, std::string* error) const {
  const std::string* v = Find(key);
  if (!v) return true;
  char* end = nullptr;
  errno = 0;
  const long l = std::strtol(v->c_str(), &end, 10);
  if (v->empty() || *end != '\0' || errno == ERANGE || l < -2147483647L || l > 2147483647L) {
    if (error) *error = Describe(key) + ": expected an integer, got '" + *v + "'";
    return false;
  }
  *out = static_cast<int>(l);
  return true;
}

bool SolverOptions::Get(const std::string& key, bool* out, std::string* error) const {
  const std::string* v = Find(key);
  if (!v) return true;
  if (*v == "true" || *v == "1" || *v == "yes" || *v == "on") {
    *out = true;
  } else if (*v == "false" || *v == "0" || *v == "no" || *v == "off") {
    *out = false;
  } else {
    if (error) *error = Describe(key) + ": expected true or false, got '" + *v + "'";
    return false;
  }
  return true;
}

bool SolverOptions::Get(const std::string& key, std::string* out, std::string*) const {
  const std::string* v = Find(key);
  if (v) *out = *v;
  return true;
}

bool SolverOptions::GetChoice(const std::string& key, const std::vector<std::string>& choices, std::string* out,
                              std::string* error) const {
  const std::string* v = Find(key);
  if (!v) return true;
  for (const auto& c : choices)
    if (*v == c) {
      *out = *v;
      return true;
    }
  if (error) {
    std::string list;
    for (const auto& c : choices) list += (list.empty() ? "" : ", ") + c;
    *error = Describe(key) + ": '" + *v + "' is not one of " + list;
  }
  return false;
}

bool SolverOptions::CheckAllUsed(std::string* error) const {
  for (const auto& [k, v] : values_) {
    if (!used_.count(k)) {
      if (error) *error = Describe(k) + ": unknown option";
      return false;
    }
  }
  return true;
}

}  // namespace lps
