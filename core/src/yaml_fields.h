// The checked readers of YAML fields that every configuration section uses:
// each error names the file, the line and the field ("lps.yaml:24:
// transmitters[0].planes[1]: expected a number, got 'x'") and is thrown as
// ConfigError; unknown keys are errors that list the allowed ones.
#pragma once

#include <lps/config.h>

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <set>
#include <sstream>
#include <string>

namespace lps {

// Parses `text` as YAML and hands the root to `parse` (a YamlFields
// parser's Parse). A syntax error, or anything yaml-cpp or the parser throws
// but ConfigError, becomes a ConfigError naming `name` and the line yaml-cpp
// knows: never an exception that aborts the caller.
template <class Parse>
auto ParseYamlText(const std::string& text, const std::string& name, Parse&& parse) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw ConfigError(name + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
  }
  try {
    return parse(root);
  } catch (const ConfigError&) {
    throw;
  } catch (const YAML::Exception& e) {
    throw ConfigError(name + (e.mark.is_null() ? std::string() : ":" + std::to_string(e.mark.line + 1)) +
                      ": malformed configuration: " + e.msg);
  } catch (const std::exception& e) {
    throw ConfigError(name + ": malformed configuration: " + e.what());
  }
}

class YamlFields {
 public:
  explicit YamlFields(std::string file) : file_(std::move(file)) {}
  const std::string& file() const { return file_; }

  [[noreturn]] void Fail(const YAML::Node& n, const std::string& field, const std::string& what) const {
    std::ostringstream os;
    os << file_;
    if (n.IsDefined() && n.Mark().line >= 0) os << ":" << n.Mark().line + 1;
    os << ": " << field << ": " << what;
    throw ConfigError(os.str());
  }

  // A mapping key as a string: keys must be plain scalars (a map, list or
  // null as a key is an error naming where, not a YAML exception).
  std::string Key(const YAML::Node& k, const std::string& field) const {
    if (!k.IsScalar()) Fail(k, field.empty() ? std::string("(top level)") : field, "keys must be plain strings");
    return k.Scalar();
  }

  void CheckKeys(const YAML::Node& map, const std::string& field, const std::set<std::string>& allowed) const {
    if (!map.IsMap()) Fail(map, field.empty() ? std::string("(top level)") : field, "expected a mapping");
    for (const auto& kv : map) {
      const std::string k = Key(kv.first, field);
      if (!allowed.count(k)) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        Fail(kv.first, field.empty() ? k : field + "." + k, "unknown key (allowed: " + list + ")");
      }
    }
  }

  YAML::Node Required(const YAML::Node& map, const std::string& key, const std::string& field) const {
    YAML::Node n = map[key];
    if (!n.IsDefined() || n.IsNull()) Fail(map, field + "." + key, "missing field");
    return n;
  }

  double Double(const YAML::Node& n, const std::string& field) const {
    if (!n.IsScalar()) Fail(n, field, "expected a number");
    try {
      const double d = n.as<double>();
      if (!std::isfinite(d)) Fail(n, field, "not a finite number");
      return d;
    } catch (const YAML::BadConversion&) {
      Fail(n, field, "expected a number, got '" + n.Scalar() + "'");
    }
  }

  int Int(const YAML::Node& n, const std::string& field) const {
    if (!n.IsScalar()) Fail(n, field, "expected an integer");
    try {
      return n.as<int>();
    } catch (const YAML::BadConversion&) {
      Fail(n, field, "expected an integer, got '" + n.Scalar() + "'");
    }
  }

  bool Bool(const YAML::Node& n, const std::string& field) const {
    if (!n.IsScalar()) Fail(n, field, "expected true or false");
    try {
      return n.as<bool>();
    } catch (const YAML::BadConversion&) {
      Fail(n, field, "expected true or false, got '" + n.Scalar() + "'");
    }
  }

  std::string String(const YAML::Node& n, const std::string& field) const {
    if (!n.IsScalar()) Fail(n, field, "expected a string");
    return n.Scalar();
  }

 protected:
  std::string file_;
};

}  // namespace lps
