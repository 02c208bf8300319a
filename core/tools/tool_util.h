// Small helpers shared by the offline tools.
#pragma once

#include <lps/config.h>

#include <cstdio>
#include <string>

namespace lps::tools {

// Loads the configuration (the default one when `path` is empty); prints the
// error and returns false on failure.
inline bool LoadConfigOrReport(std::string path, Config* cfg) {
  if (path.empty()) path = DefaultConfigPath();
  try {
    *cfg = LoadConfig(path);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return false;
  }
  return true;
}

// Splits "a>b,c" into names (both '>' and ',' separate stages).
inline std::vector<std::string> SplitChain(const std::string& s) {
  std::vector<std::string> v;
  std::string cur;
  for (char c : s) {
    if (c == '>' || c == ',') {
      if (!cur.empty()) v.push_back(cur);
      cur.clear();
    } else if (c != ' ') {
      cur += c;
    }
  }
  if (!cur.empty()) v.push_back(cur);
  return v;
}

}  // namespace lps::tools
