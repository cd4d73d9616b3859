#!/usr/bin/env bash
# Creates a DDS Security keystore in SROS2's layout with openssl (there is no sros2 on PyPI):
#
#   scripts/make_keystore.sh KEYSTORE ENCLAVE...     e.g.  keystore /apc /robot
#
#   KEYSTORE/public/ca.cert.pem (+ identity_ca / permissions_ca links)   one CA for both roles
#   KEYSTORE/private/ca.key.pem (+ links)
#   KEYSTORE/enclaves/governance.{xml,p7s}    authenticated, encrypted discovery and data
#   KEYSTORE/enclaves/<enclave>/{cert,key}.pem, identity_ca.cert.pem, permissions_ca.cert.pem,
#       governance.p7s, permissions.{xml,p7s}  (subject CN=<enclave>, every topic allowed)
#
# A keystore that exists keeps its CA, so enclaves can be added to it later. For tests and
# first steps: the keys are unencrypted and the permissions allow every topic, as
# `ros2 security create_enclave` makes them; restrict permissions.xml and re-sign it with
# `scripts/make_keystore.sh --sign KEYSTORE ENCLAVE` for a real robot.
set -euo pipefail
sign_only=false
if [ "${1:-}" = --sign ]; then sign_only=true; shift; fi
keystore=${1:?usage: make_keystore.sh [--sign] KEYSTORE ENCLAVE...}
shift
[ $# -ge 1 ] || { echo "name at least one enclave, e.g. /apc" >&2; exit 2; }
mkdir -p "$keystore"/{public,private,enclaves}
ks=$(cd "$keystore" && pwd)
days=3650
not_before=$(date -u +%Y-%m-%dT%H:%M:%S)
not_after=$(date -u -d "+$days days" +%Y-%m-%dT%H:%M:%S)

if [ ! -f "$ks/private/ca.key.pem" ]; then
  openssl ecparam -name prime256v1 -genkey -noout -out "$ks/private/ca.key.pem" 2>/dev/null
  openssl req -x509 -new -key "$ks/private/ca.key.pem" -out "$ks/public/ca.cert.pem" \
    -days "$days" -subj "/CN=apc_rl_keystore_ca" -sha256
  for role in identity_ca permissions_ca; do
    ln -sf ca.cert.pem "$ks/public/$role.cert.pem"
    ln -sf ca.key.pem "$ks/private/$role.key.pem"
  done
fi

smime_sign() {  # in.xml out.p7s
  openssl smime -sign -text -in "$1" -out "$2" -signer "$ks/public/ca.cert.pem" \
    -inkey "$ks/private/ca.key.pem"
}

if [ ! -f "$ks/enclaves/governance.p7s" ]; then
  cat > "$ks/enclaves/governance.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
  smime_sign "$ks/enclaves/governance.xml" "$ks/enclaves/governance.p7s"
fi

for enclave in "$@"; do
  case "$enclave" in /*) ;; *) echo "enclave $enclave: must be absolute, like /apc" >&2; exit 2 ;; esac
  dir="$ks/enclaves${enclave}"
  mkdir -p "$dir"
  if ! $sign_only; then
    openssl ecparam -name prime256v1 -genkey -noout -out "$dir/key.ec.pem" 2>/dev/null
    openssl pkcs8 -topk8 -nocrypt -in "$dir/key.ec.pem" -out "$dir/key.pem"
    rm -f "$dir/key.ec.pem"
    openssl req -new -key "$dir/key.pem" -out "$dir/req.pem" -subj "/CN=${enclave//\//\\/}"
    openssl x509 -req -in "$dir/req.pem" -CA "$ks/public/ca.cert.pem" \
      -CAkey "$ks/private/ca.key.pem" -out "$dir/cert.pem" -days "$days" -sha256 \
      -set_serial "0x$(openssl rand -hex 8)" 2>/dev/null
    rm -f "$dir/req.pem"
    cp "$ks/public/ca.cert.pem" "$dir/identity_ca.cert.pem"
    cp "$ks/public/ca.cert.pem" "$dir/permissions_ca.cert.pem"
    cp "$ks/enclaves/governance.p7s" "$dir/governance.p7s"
    cat > "$dir/permissions.xml" <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170801/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$enclave">
      <subject_name>CN=$enclave</subject_name>
      <validity><not_before>$not_before</not_before><not_after>$not_after</not_after></validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish><topics><topic>*</topic></topics></publish>
        <subscribe><topics><topic>*</topic></topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
EOF
  fi
  smime_sign "$dir/permissions.xml" "$dir/permissions.p7s"
  echo "enclave $enclave: $dir"
done
