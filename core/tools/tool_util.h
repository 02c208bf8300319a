// Small helpers shared by the offline tools.
#pragma once

#include <lps/config.h>
#include <lps/site.h>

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

// Loads a site configuration and picks the body: `body_id`, or the site's
// only body when it is -1. Prints the error and returns false on failure.
inline bool LoadSiteAndBody(const std::string& path, int body_id, SiteConfig* site, Body* body) {
  try {
    *site = LoadSite(path);
  } catch (const ConfigError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return false;
  }
  const Body* b = body_id >= 0 ? site->FindBody(body_id) : (site->bodies.size() == 1 ? &site->bodies[0] : nullptr);
  if (!b) {
    if (body_id >= 0)
      std::fprintf(stderr, "error: %s: no body with id %d\n", path.c_str(), body_id);
    else
      std::fprintf(stderr, "error: %s declares %zu bodies: choose one with --body\n", path.c_str(), site->bodies.size());
    return false;
  }
  *body = *b;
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
