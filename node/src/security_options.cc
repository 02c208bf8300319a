#include <lps_node/security_options.h>

#include <fstream>
#include <set>
#include <sstream>
#include <system_error>

namespace lps::node {

namespace fs = std::filesystem;

namespace {

const char* const kFields[] = {"identity_ca",    "identity_certificate", "private_key",
                               "permissions_ca", "governance",           "permissions"};

std::string Where(const Config& cfg, const YAML::Node& n) {
  std::ostringstream os;
  if (n.IsDefined() && n.Mark().line < 0) return "command line (--security-*)";  // SecurityFlags::Apply
  os << (cfg.path.empty() ? std::string("<config>") : cfg.path);
  if (n.IsDefined()) os << ":" << n.Mark().line + 1;
  return os.str();
}

[[noreturn]] void Fail(const Config& cfg, const YAML::Node& n, const std::string& field, const std::string& what) {
  throw ConfigError(Where(cfg, n) + ": node.security" + (field.empty() ? "" : "." + field) + ": " + what);
}

std::string StripFileUri(std::string s) {
  if (s.rfind("file://", 0) == 0) return s.substr(7);
  if (s.rfind("file:", 0) == 0) return s.substr(5);
  return s;
}

// What the file must hold, by field.
enum class Kind { CERTIFICATE, PRIVATE_KEY, SIGNED_DOCUMENT };
Kind KindOf(const std::string& field) {
  if (field == "private_key") return Kind::PRIVATE_KEY;
  if (field == "governance" || field == "permissions") return Kind::SIGNED_DOCUMENT;
  return Kind::CERTIFICATE;
}

// "" or what is wrong with the file at path for that field.
std::string CheckFile(const std::string& field, const std::string& path) {
  if (path.empty()) return "required when security is enabled (docs/security.md)";
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) return path + ": no such file";
  if (!fs::is_regular_file(st)) return path + ": not a regular file";
  std::ifstream f(path, std::ios::binary);
  if (!f) return path + ": cannot be read (permissions?)";
  constexpr std::streamsize kMax = 1 << 20;
  std::string text(static_cast<size_t>(kMax), '\0');
  f.read(&text[0], kMax);
  text.resize(static_cast<size_t>(f.gcount()));
  if (text.empty()) return path + ": empty file";
  const auto has = [&](const char* s) { return text.find(s) != std::string::npos; };
  switch (KindOf(field)) {
    case Kind::CERTIFICATE:
      if (!has("-----BEGIN CERTIFICATE-----"))
        return path + ": not a PEM certificate (no -----BEGIN CERTIFICATE----- line)";
      break;
    case Kind::PRIVATE_KEY:
      if (has("ENCRYPTED"))
        return path + ": an encrypted private key; LPS passes no password to Fast DDS, so give it an unencrypted "
                      "one readable by this service only (openssl pkey -in KEY -out PLAIN)";
      if (has("-----BEGIN CERTIFICATE-----")) return path + ": holds a certificate; private_key must be the key alone";
      if (!has("-----BEGIN") || !has("PRIVATE KEY-----"))
        return path + ": not a PEM private key (no -----BEGIN ... PRIVATE KEY----- line)";
      break;
    case Kind::SIGNED_DOCUMENT:
      if (has("MIME-Version") && has("pkcs7-signature")) break;
      if (has("-----BEGIN PKCS7-----")) break;
      if (has("<dds"))
        return path + ": an unsigned XML document; sign it with the permissions CA (openssl smime -sign -text -in " +
               path + " -out SIGNED.p7s -signer permissions_ca.pem -inkey permissions_ca_key.pem; docs/security.md)";
      return path + ": not an S/MIME signed document (no MIME-Version / pkcs7-signature)";
  }
  return "";
}

}  // namespace

std::vector<std::pair<const char*, const std::string*>> SecurityOptions::Files() const {
  return {{kFields[0], &identity_ca},    {kFields[1], &identity_certificate}, {kFields[2], &private_key},
          {kFields[3], &permissions_ca}, {kFields[4], &governance},           {kFields[5], &permissions}};
}

void ParseSecurityOptions(const Config& cfg, const YAML::Node& sec, const fs::path& base, SecurityOptions* o) {
  *o = SecurityOptions();
  if (sec.IsNull()) Fail(cfg, sec, "", "empty section: give the six files (docs/security.md), or remove it");
  if (!sec.IsMap()) Fail(cfg, sec, "", "expected a mapping");
  std::set<std::string> ok(std::begin(kFields), std::end(kFields));
  ok.insert("enabled");
  for (const auto& kv : sec) {
    if (!kv.first.IsScalar()) Fail(cfg, kv.first, "", "keys must be plain strings");
    if (!ok.count(kv.first.Scalar())) {
      std::string list;
      for (const auto& a : ok) list += (list.empty() ? "" : ", ") + a;
      Fail(cfg, kv.first, kv.first.Scalar(), "unknown key (allowed: " + list + ")");
    }
  }
  o->enabled = true;
  if (const YAML::Node e = sec["enabled"]) {
    if (!e.IsScalar()) Fail(cfg, e, "enabled", "expected true or false");
    try {
      o->enabled = e.as<bool>();
    } catch (const YAML::BadConversion&) {
      Fail(cfg, e, "enabled", "expected true or false, got '" + e.Scalar() + "'");
    }
  }
  std::string* dst[] = {&o->identity_ca,    &o->identity_certificate, &o->private_key,
                        &o->permissions_ca, &o->governance,           &o->permissions};
  for (size_t i = 0; i < 6; ++i) {
    const YAML::Node v = sec[kFields[i]];
    if (!v) continue;
    if (!v.IsScalar() || v.Scalar().empty()) Fail(cfg, v, kFields[i], "expected a file path");
    fs::path p(StripFileUri(v.Scalar()));
    if (p.is_relative()) p = base / p;
    *dst[i] = p.lexically_normal().string();
  }
  if (!o->enabled) return;
  for (size_t i = 0; i < 6; ++i) {
    const YAML::Node v = sec[kFields[i]];
    const std::string what = CheckFile(kFields[i], *dst[i]);
    if (!what.empty()) Fail(cfg, v ? v : sec, kFields[i], what);
  }
}

std::string CheckSecurityFiles(const SecurityOptions& o) {
  if (!o.enabled) return "";
  for (const auto& [field, path] : o.Files()) {
    const std::string what = CheckFile(field, *path);
    if (!what.empty()) return std::string("node.security.") + field + ": " + what;
  }
  return "";
}

std::vector<std::pair<std::string, std::string>> SecurityProperties(const SecurityOptions& o) {
  if (!o.enabled) return {};
  const auto uri = [](const std::string& p) {
    std::error_code ec;
    const fs::path a = fs::absolute(p, ec);
    // Fast DDS 2.9 takes "file://" + the path only ("file:/x" is refused).
    return "file://" + (ec ? p : a.lexically_normal().string());
  };
  const std::string auth = "dds.sec.auth.builtin.PKI-DH.", access = "dds.sec.access.builtin.Access-Permissions.";
  return {{"dds.sec.auth.plugin", "builtin.PKI-DH"},
          {auth + "identity_ca", uri(o.identity_ca)},
          {auth + "identity_certificate", uri(o.identity_certificate)},
          {auth + "private_key", uri(o.private_key)},
          {"dds.sec.access.plugin", "builtin.Access-Permissions"},
          {access + "permissions_ca", uri(o.permissions_ca)},
          {access + "governance", uri(o.governance)},
          {access + "permissions", uri(o.permissions)},
          {"dds.sec.crypto.plugin", "builtin.AES-GCM-GMAC"}};
}

bool SecurityFlags::Any() const {
  return off || !dir.empty() || !identity_ca.empty() || !identity_certificate.empty() || !private_key.empty() ||
         !permissions_ca.empty() || !governance.empty() || !permissions.empty();
}

void SecurityFlags::Apply(Config* cfg) const {
  if (!Any()) return;
  if (!cfg->node.IsDefined() || cfg->node.IsNull()) cfg->node = YAML::Node(YAML::NodeType::Map);
  if (!cfg->node.IsMap()) return;  // ParseNodeOptions reports it
  if (off) {
    YAML::Node s(YAML::NodeType::Map);
    s["enabled"] = false;
    cfg->node["security"] = s;
    return;
  }
  // A new map: the file's entries keep their nodes (errors give their line),
  // the flags' are new nodes (errors say "command line").
  YAML::Node s(YAML::NodeType::Map);
  if (const YAML::Node file = cfg->node["security"]; file && file.IsMap())
    for (const auto& kv : file) s[kv.first.Scalar()] = kv.second;
  // Flags are relative to the working directory, the file's entries to its directory.
  const auto abs = [](const std::string& p) {
    std::error_code ec;
    const fs::path a = fs::absolute(StripFileUri(p), ec);
    return (ec ? fs::path(p) : a).lexically_normal().string();
  };
  const auto put = [&s](const char* k, const std::string& v) {  // a new node: no mark, no write into cfg's own
    s.remove(k);
    s[k] = YAML::Node(v);
  };
  if (!dir.empty()) {
    fs::path d(abs(dir));
    if (!d.has_filename()) d = d.parent_path();  // "pki/node/"
    put("identity_ca", (d.parent_path() / "identity_ca.pem").string());
    put("identity_certificate", (d / "cert.pem").string());
    put("private_key", (d / "key.pem").string());
    put("permissions_ca", (d.parent_path() / "permissions_ca.pem").string());
    put("governance", (d.parent_path() / "governance.p7s").string());
    put("permissions", (d / "permissions.p7s").string());
  }
  const std::pair<const char*, const std::string*> set[] = {
      {"identity_ca", &identity_ca},       {"identity_certificate", &identity_certificate},
      {"private_key", &private_key},       {"permissions_ca", &permissions_ca},
      {"governance", &governance},         {"permissions", &permissions}};
  for (const auto& [k, v] : set)
    if (!v->empty()) put(k, abs(*v));
  s.remove("enabled");
  s["enabled"] = YAML::Node(true);
  cfg->node["security"] = s;
}

}  // namespace lps::node
