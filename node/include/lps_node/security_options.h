// DDS Security settings (docs/security.md): the `node.security:`
// section of the LPS configuration, read by lps_node, lps_sim_pub and
// lps_echo alike (each with its own identity), and by every participant
// LpsParticipant creates.
//
//   node:
//     security:
//       enabled: true                          # default when the section is present
//       identity_ca: pki/identity_ca.pem       # CA that signs every participant's identity certificate
//       identity_certificate: pki/node/cert.pem
//       private_key: pki/node/key.pem          # PEM, not encrypted
//       permissions_ca: pki/permissions_ca.pem # CA that signs governance and permissions
//       governance: pki/governance.p7s         # S/MIME signed governance document
//       permissions: pki/node/permissions.p7s  # S/MIME signed permissions of this identity
//
// Relative paths are resolved against the configuration file's directory
// (like node.qos_file); a `file:` prefix is accepted. Every file is checked
// when the configuration is read: it must exist, be readable and look like
// what the field needs (a PEM certificate, an unencrypted PEM private key,
// an S/MIME signed document); the error names the field and the file.
// With security on, a participant uses Fast DDS's builtin plugins PKI-DH
// (authentication), Access-Permissions (access control) and AES-GCM-GMAC
// (cryptography). Whether they accept the credentials (certificate signed by
// the CA, key matching it, documents signed, subject granted) is decided by
// Fast DDS when the participant is created.
#pragma once

#include <lps/config.h>

#include <filesystem>
#include <string>
#include <utility>
#include <vector>

namespace lps::node {

struct SecurityOptions {
  bool enabled = false;
  // Absolute or relative to the working directory after parsing.
  std::string identity_ca, identity_certificate, private_key, permissions_ca, governance, permissions;

  // (field name, path) of the six files, in the order above.
  std::vector<std::pair<const char*, const std::string*>> Files() const;
};

// Parses `sec` (the node.security node) into *o. Throws ConfigError
// "<file>:<line>: node.security.<field>: <what>" naming the field and the
// file. base: the configuration file's directory.
void ParseSecurityOptions(const Config& cfg, const YAML::Node& sec, const std::filesystem::path& base,
                          SecurityOptions* o);

// Checks the six files of an enabled *o (exist, readable, content of the
// right kind). "" when fine, else "node.security.<field>: <file>: <what>".
std::string CheckSecurityFiles(const SecurityOptions& o);

// The DomainParticipantQos properties that switch the builtin plugins on
// with o's files (name, value; values are file:// + the absolute path, the form Fast DDS 2.9 reads). Empty when disabled.
std::vector<std::pair<std::string, std::string>> SecurityProperties(const SecurityOptions& o);

// The command-line form of the section, shared by lps_node, lps_sim_pub and
// lps_echo: each field that is set replaces the configuration's (relative
// to the working directory); `off` switches security off. Apply() writes
// them into cfg.node["security"] before ParseNodeOptions, so the same checks
// apply to flags and files.
struct SecurityFlags {
  std::string dir;  // a demo PKI identity: <dir>/../identity_ca.pem, <dir>/cert.pem, ... (make_demo_pki.sh layout)
  std::string identity_ca, identity_certificate, private_key, permissions_ca, governance, permissions;
  bool off = false;
  bool Any() const;
  void Apply(Config* cfg) const;  // throws ConfigError on a node section that is not a mapping
};

}  // namespace lps::node
