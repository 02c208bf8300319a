// The node.security section (lps_node/security_options.h):
// parsing, path resolution against the configuration file's directory, the
// checks of each file with errors naming the field and the file, the
// --security-* flags, and the Fast DDS properties. No DDS, no openssl: the
// files are written here with just enough PEM / S/MIME shape for the checks
// (whether Fast DDS accepts real credentials is tests/security/security_test.sh).
#include <lps_node/node_options.h>

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>

namespace lps::node {
namespace {

namespace fs = std::filesystem;

const char* kBase = R"(transmitters:
  - id: 1
    rev_per_s: 30
    planes:
      - {a: 0.0,         b: -0.79452674, c: 0.60722917, d: 0.0}
      - {a: -0.81989998, b: 0.00766409,  c: 0.57245549, d: 0.0027458}
    chain: [closed_form_3pt, ml_refine]
landmarks:
  - {id: 1, x: 6.610839, y: 0.129120, z: 0.952740}
  - {id: 2, x: 4.719442, y: 1.728299, z: 2.153040}
  - {id: 3, x: 4.723476, y: 2.703185, z: 2.150540}
node:
  qos_file: ""
)";

const char* kCert = "-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n";
const char* kKey = "-----BEGIN PRIVATE KEY-----\nMIGH\n-----END PRIVATE KEY-----\n";
const char* kSigned =
    "MIME-Version: 1.0\nContent-Type: multipart/signed; protocol=\"application/x-pkcs7-signature\"; "
    "micalg=\"sha-256\"; boundary=\"X\"\n\n--X\nContent-Type: text/plain\n\n<dds/>\n--X--\n";

class SecurityOptionsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("lps_security_options_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_ / "pki" / "node");
    Write("pki/identity_ca.pem", kCert);
    Write("pki/permissions_ca.pem", kCert);
    Write("pki/governance.p7s", kSigned);
    Write("pki/node/cert.pem", kCert);
    Write("pki/node/key.pem", kKey);
    Write("pki/node/permissions.p7s", kSigned);
  }
  void TearDown() override { fs::remove_all(dir_); }
  void Write(const std::string& rel, const std::string& text) { std::ofstream(dir_ / rel) << text; }
  // The six fields with paths relative to the configuration file, overridden by `over`.
  std::string Section(const std::map<std::string, std::string>& over = {}) {
    std::map<std::string, std::string> f = {{"identity_ca", "pki/identity_ca.pem"},
                                            {"identity_certificate", "pki/node/cert.pem"},
                                            {"private_key", "pki/node/key.pem"},
                                            {"permissions_ca", "pki/permissions_ca.pem"},
                                            {"governance", "pki/governance.p7s"},
                                            {"permissions", "pki/node/permissions.p7s"}};
    for (const auto& [k, v] : over) f[k] = v;
    std::string s = "  security:\n";
    for (const auto& [k, v] : f)
      if (!v.empty()) s += "    " + k + ": " + v + "\n";
    return s;
  }
  Config Load(const std::string& section) {
    const fs::path p = dir_ / "lps.yaml";
    std::ofstream(p) << kBase << section;
    return LoadConfig(p.string());
  }
  NodeOptions Parse(const std::string& section) { return ParseNodeOptions(Load(section)); }
  std::string ErrorOf(const std::string& section) {
    try {
      Parse(section);
    } catch (const ConfigError& e) {
      return e.what();
    }
    return "";
  }
  fs::path dir_;
};

TEST_F(SecurityOptionsTest, AbsentSectionIsOff) {
  const NodeOptions o = Parse("");
  EXPECT_FALSE(o.security.enabled);
  EXPECT_TRUE(SecurityProperties(o.security).empty());
  EXPECT_EQ(CheckSecurityFiles(o.security), "");
}

TEST_F(SecurityOptionsTest, RelativePathsResolveAgainstTheConfigDirectory) {
  const NodeOptions o = Parse(Section());
  ASSERT_TRUE(o.security.enabled);
  EXPECT_EQ(o.security.identity_certificate, (dir_ / "pki/node/cert.pem").lexically_normal().string());
  EXPECT_EQ(o.security.governance, (dir_ / "pki/governance.p7s").lexically_normal().string());
  EXPECT_EQ(CheckSecurityFiles(o.security), "");
  // file: URIs and absolute paths are taken as they are.
  const std::string abs_key = (dir_ / "pki/node/key.pem").string();
  const NodeOptions u = Parse(Section({{"private_key", "file:" + abs_key}}));
  EXPECT_EQ(u.security.private_key, abs_key);
}

TEST_F(SecurityOptionsTest, PropertiesSwitchOnTheThreeBuiltinPlugins) {
  const NodeOptions o = Parse(Section());
  std::map<std::string, std::string> p;
  for (const auto& [k, v] : SecurityProperties(o.security)) p[k] = v;
  EXPECT_EQ(p.size(), 9u);
  EXPECT_EQ(p["dds.sec.auth.plugin"], "builtin.PKI-DH");
  EXPECT_EQ(p["dds.sec.access.plugin"], "builtin.Access-Permissions");
  EXPECT_EQ(p["dds.sec.crypto.plugin"], "builtin.AES-GCM-GMAC");
  EXPECT_EQ(p["dds.sec.auth.builtin.PKI-DH.identity_ca"], "file://" + o.security.identity_ca);
  EXPECT_EQ(p["dds.sec.auth.builtin.PKI-DH.identity_certificate"], "file://" + o.security.identity_certificate);
  EXPECT_EQ(p["dds.sec.auth.builtin.PKI-DH.private_key"], "file://" + o.security.private_key);
  EXPECT_EQ(p["dds.sec.access.builtin.Access-Permissions.permissions_ca"], "file://" + o.security.permissions_ca);
  EXPECT_EQ(p["dds.sec.access.builtin.Access-Permissions.governance"], "file://" + o.security.governance);
  EXPECT_EQ(p["dds.sec.access.builtin.Access-Permissions.permissions"], "file://" + o.security.permissions);
}

TEST_F(SecurityOptionsTest, ErrorsNameTheFieldTheFileAndTheLine) {
  std::string e = ErrorOf(Section({{"identity_ca", "pki/missing.pem"}}));
  EXPECT_NE(e.find("lps.yaml:"), std::string::npos) << e;
  EXPECT_NE(e.find("node.security.identity_ca: "), std::string::npos) << e;
  EXPECT_NE(e.find("pki/missing.pem: no such file"), std::string::npos) << e;

  e = ErrorOf(Section({{"permissions", ""}}));
  EXPECT_NE(e.find("node.security.permissions: required"), std::string::npos) << e;

  e = ErrorOf(Section({{"identity_certificate", "pki/node/key.pem"}}));
  EXPECT_NE(e.find("node.security.identity_certificate: "), std::string::npos) << e;
  EXPECT_NE(e.find("not a PEM certificate"), std::string::npos) << e;

  e = ErrorOf(Section({{"private_key", "pki/node/cert.pem"}}));
  EXPECT_NE(e.find("node.security.private_key: "), std::string::npos) << e;

  Write("pki/enc.pem", "-----BEGIN ENCRYPTED PRIVATE KEY-----\nMII\n-----END ENCRYPTED PRIVATE KEY-----\n");
  e = ErrorOf(Section({{"private_key", "pki/enc.pem"}}));
  EXPECT_NE(e.find("encrypted private key"), std::string::npos) << e;

  Write("pki/governance.xml", "<?xml version=\"1.0\"?>\n<dds><domain_access_rules/></dds>\n");
  e = ErrorOf(Section({{"governance", "pki/governance.xml"}}));
  EXPECT_NE(e.find("node.security.governance: "), std::string::npos) << e;
  EXPECT_NE(e.find("an unsigned XML document"), std::string::npos) << e;

  e = ErrorOf(Section({{"permissions", "pki"}}));
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;

  Write("pki/empty.p7s", "");
  e = ErrorOf(Section({{"permissions", "pki/empty.p7s"}}));
  EXPECT_NE(e.find("empty file"), std::string::npos) << e;

  e = ErrorOf(Section() + "    colour: blue\n");
  EXPECT_NE(e.find("node.security.colour: unknown key"), std::string::npos) << e;

  e = ErrorOf("  security:\n");
  EXPECT_NE(e.find("node.security: empty section"), std::string::npos) << e;

  e = ErrorOf(Section() + "    enabled: maybe\n");
  EXPECT_NE(e.find("node.security.enabled: expected true or false"), std::string::npos) << e;
}

TEST_F(SecurityOptionsTest, DisabledSectionChecksNoFiles) {
  const NodeOptions o = Parse(Section({{"identity_ca", "pki/missing.pem"}}) + "    enabled: false\n");
  EXPECT_FALSE(o.security.enabled);
  EXPECT_TRUE(SecurityProperties(o.security).empty());
}

TEST_F(SecurityOptionsTest, FlagsReplaceTheSectionAndUseTheDemoLayout) {
  const fs::path cwd = fs::current_path();
  fs::current_path(dir_);
  SecurityFlags f;
  f.dir = "pki/node/";  // relative to the working directory, trailing slash allowed
  Config c = Load("");
  f.Apply(&c);
  NodeOptions o = ParseNodeOptions(c);
  EXPECT_TRUE(o.security.enabled);
  EXPECT_EQ(o.security.identity_ca, (dir_ / "pki/identity_ca.pem").string());
  EXPECT_EQ(o.security.private_key, (dir_ / "pki/node/key.pem").string());
  EXPECT_EQ(o.security.governance, (dir_ / "pki/governance.p7s").string());

  // One field over the file's section; the others stay.
  SecurityFlags g;
  g.private_key = "pki/other_key.pem";
  c = Load(Section());
  g.Apply(&c);
  std::string e;
  try {
    ParseNodeOptions(c);
  } catch (const ConfigError& x) {
    e = x.what();
  }
  EXPECT_NE(e.find("command line (--security-*): node.security.private_key: "), std::string::npos) << e;
  EXPECT_NE(e.find((dir_ / "pki/other_key.pem").string() + ": no such file"), std::string::npos) << e;

  SecurityFlags off;
  off.off = true;
  c = Load(Section({{"identity_ca", "pki/missing.pem"}}));
  off.Apply(&c);
  EXPECT_FALSE(ParseNodeOptions(c).security.enabled);
  fs::current_path(cwd);
}

}  // namespace
}  // namespace lps::node
