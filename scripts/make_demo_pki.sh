#!/usr/bin/env bash
# Creates a demo PKI for DDS Security (docs/security.md) with openssl:
#
#   identity_ca.pem, identity_ca_key.pem        identity CA (ECDSA prime256v1, self-signed)
#   permissions_ca.pem, permissions_ca_key.pem  permissions CA (ECDSA prime256v1, self-signed)
#   governance.xml, governance.p7s              the domain governance, and its S/MIME signature by the permissions CA
#   <who>/cert.pem, <who>/key.pem               an identity certificate (signed by the identity CA) and its key
#   <who>/permissions.xml, permissions.p7s      that identity's permissions, signed by the permissions CA
#   <who>/security.yaml                         the `node: security:` section that uses them
#
# for <who> in
#   node       lps_node:     subscribes <prefix>timing, <prefix>rate, rt/*; publishes <prefix>pose, <prefix>health, rt/*
#   sim        lps_sim_pub:  publishes <prefix>timing, <prefix>rate, <prefix>truth
#   reader     lps_echo:     subscribes <prefix>pose, <prefix>health, <prefix>truth, rt/*
#   no_timing  a valid identity NOT allowed to publish <prefix>timing (publishes <prefix>rate and
#              <prefix>truth, subscribes like the reader): for the tests
#   bench      lps_bench_e2e's driver: publishes <prefix>timing, subscribes <prefix>pose
#
# The governance (every domain 0-232) refuses unauthenticated participants
# (allow_unauthenticated_participants false), checks every participant's
# permissions to join (enable_join_access_control true), and protects the
# topics <prefix>* and rt/* (read and write access control, discovery and
# liveliness protection, metadata and data ENCRYPT with AES-GCM). Topics that
# no rule names cannot be used at all by a secure participant.
#
# The keys are not encrypted (Fast DDS reads them without a password): a demo
# PKI, for tests and for trying the set-up. A deployment keeps its CA keys
# offline and its identity keys readable by their service only.
#
# Usage: scripts/make_demo_pki.sh OUTDIR [--prefix lps/] [--days 3650]
set -euo pipefail

usage() { echo "usage: $0 OUTDIR [--prefix lps/] [--days N]" >&2; exit 2; }
[[ $# -ge 1 ]] || usage
out="$1"; shift
prefix="lps/"
days=3650
while [[ $# -gt 0 ]]; do
  case "$1" in
    --prefix) prefix="${2:?--prefix needs a value}"; shift 2 ;;
    --days) days="${2:?--days needs a value}"; shift 2 ;;
    *) usage ;;
  esac
done
command -v openssl >/dev/null || { echo "make_demo_pki: openssl not found (apt-get install openssl)" >&2; exit 1; }
[[ "$days" =~ ^[1-9][0-9]*$ ]] || { echo "make_demo_pki: --days must be a positive integer, got '$days'" >&2; exit 2; }

mkdir -p "$out"
out="$(cd "$out" && pwd)"
cd "$out"
umask 077  # private keys: owner only
log="$out/openssl.log"
: >"$log"
ossl() { openssl "$@" >>"$log" 2>&1 || { echo "make_demo_pki: openssl $1 failed; see $log" >&2; tail -5 "$log" >&2; exit 1; }; }

# ---- the two CAs
ca_ext="$out/ca.ext"
cat >"$ca_ext" <<'EOF'
[req]
distinguished_name = dn
prompt = no
[dn]
[v3_ca]
basicConstraints = critical, CA:TRUE
keyUsage = critical, keyCertSign, cRLSign, digitalSignature
subjectKeyIdentifier = hash
[v3_leaf]
basicConstraints = critical, CA:FALSE
keyUsage = critical, digitalSignature, keyAgreement
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid
EOF
make_ca() {  # name subject
  ossl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$1_key.pem"
  ossl req -x509 -new -key "$1_key.pem" -sha256 -days "$days" -subj "$2" -config "$ca_ext" -extensions v3_ca \
    -out "$1.pem"
}
make_ca identity_ca "/C=DE/O=LPS demo/CN=LPS demo identity CA"
make_ca permissions_ca "/C=DE/O=LPS demo/CN=LPS demo permissions CA"

# ---- governance
domains='<domains><id_range><min>0</min><max>232</max></id_range></domains>'
topic_rule() {  # expression
  cat <<EOF
        <topic_rule>
          <topic_expression>$1</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
EOF
}
cat >governance.xml <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- LPS demo governance (scripts/make_demo_pki.sh, docs/security.md). -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      $domains
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
$(topic_rule "${prefix}*")
$(topic_rule "rt/*")
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
sign() {  # xml -> p7s (S/MIME, clear text, signed by the permissions CA)
  ossl smime -sign -in "$1" -text -out "$2" -signer permissions_ca.pem -inkey permissions_ca_key.pem
}
sign governance.xml governance.p7s

# ---- identities
not_before="$(date -u -d '-1 day' +%Y-%m-%dT%H:%M:%S)"
not_after="$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%S)"
topics() {  # list of topic names -> <topics>
  local t s="<topics>"
  for t in "$@"; do s+="<topic>$t</topic>"; done
  echo "$s</topics>"
}
identity() {  # who common-name publish-topics subscribe-topics (space-separated; "" = none)
  local who="$1" cn="$2" pub="$3" sub="$4"
  local -
  set -f  # rt/* is a topic pattern, not a file glob
  mkdir -p "$who"
  ossl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$who/key.pem"
  ossl req -new -key "$who/key.pem" -subj "/C=DE/O=LPS demo/CN=$cn" -out "$who/cert.csr"
  ossl x509 -req -in "$who/cert.csr" -CA identity_ca.pem -CAkey identity_ca_key.pem -CAcreateserial -sha256 \
    -days "$days" -extfile "$ca_ext" -extensions v3_leaf -out "$who/cert.pem"
  rm -f "$who/cert.csr"
  # The subject exactly as Fast DDS reads it from the certificate (RFC 2253).
  local subject
  subject="$(openssl x509 -in "$who/cert.pem" -noout -subject -nameopt RFC2253 | sed 's/^subject=//')"
  {
    echo '<?xml version="1.0" encoding="UTF-8"?>'
    echo "<!-- LPS demo permissions of $cn (scripts/make_demo_pki.sh, docs/security.md). -->"
    echo '<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'
    echo '     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_permissions.xsd">'
    echo '  <permissions>'
    echo "    <grant name=\"$cn\">"
    echo "      <subject_name>$subject</subject_name>"
    echo "      <validity><not_before>$not_before</not_before><not_after>$not_after</not_after></validity>"
    echo '      <allow_rule>'
    echo "        $domains"
    [[ -n "$pub" ]] && echo "        <publish>$(topics $pub)</publish>"
    [[ -n "$sub" ]] && echo "        <subscribe>$(topics $sub)</subscribe>"
    echo '      </allow_rule>'
    echo '      <default>DENY</default>'
    echo '    </grant>'
    echo '  </permissions>'
    echo '</dds>'
  } >"$who/permissions.xml"
  sign "$who/permissions.xml" "$who/permissions.p7s"
  # Paths relative to this file's directory, as node.qos_file is resolved.
  cat >"$who/security.yaml" <<EOF
# DDS Security for $cn (paste under the configuration's node: section, with
# the paths made relative to that file or absolute; docs/security.md).
security:
  identity_ca: $out/identity_ca.pem
  identity_certificate: $out/$who/cert.pem
  private_key: $out/$who/key.pem
  permissions_ca: $out/permissions_ca.pem
  governance: $out/governance.p7s
  permissions: $out/$who/permissions.p7s
EOF
}
p="$prefix"
identity node lps_node "${p}pose ${p}health rt/*" "${p}timing ${p}rate rt/*"
identity sim lps_sim_pub "${p}timing ${p}rate ${p}truth" ""
identity reader lps_reader "" "${p}pose ${p}health ${p}truth rt/*"
identity no_timing lps_no_timing "${p}rate ${p}truth" "${p}pose ${p}health ${p}truth"
identity bench lps_bench "${p}timing" "${p}pose"
rm -f identity_ca.srl "$ca_ext"
echo "make_demo_pki: demo PKI in $out (identities: node sim reader no_timing bench; topics ${prefix}* and rt/*)"
