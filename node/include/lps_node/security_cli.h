// The --security-* flags of lps_node, lps_sim_pub and lps_echo (CLI11,
// header only): the same settings as the node.security section
// (lps_node/security_options.h, docs/security.md), for giving each process
// its own identity with one shared configuration file.
#pragma once

#include <lps_node/security_options.h>

#include <CLI/CLI.hpp>

namespace lps::node {

inline void AddSecurityFlags(CLI::App& app, SecurityFlags* f) {
  const char* g = "DDS Security (docs/security.md)";
  app.add_option("--security-dir", f->dir,
                 "an identity directory of scripts/make_demo_pki.sh (cert.pem, key.pem, permissions.p7s; the CAs "
                 "and governance.p7s in its parent)")
      ->group(g);
  app.add_option("--security-identity-ca", f->identity_ca, "identity CA certificate (PEM)")->group(g);
  app.add_option("--security-certificate", f->identity_certificate, "this participant's identity certificate (PEM)")
      ->group(g);
  app.add_option("--security-private-key", f->private_key, "its private key (PEM, unencrypted)")->group(g);
  app.add_option("--security-permissions-ca", f->permissions_ca, "permissions CA certificate (PEM)")->group(g);
  app.add_option("--security-governance", f->governance, "signed governance document (S/MIME)")->group(g);
  app.add_option("--security-permissions", f->permissions, "signed permissions document of this identity (S/MIME)")
      ->group(g);
  app.add_flag("--no-security", f->off, "switch node.security off")->group(g);
}

}  // namespace lps::node
