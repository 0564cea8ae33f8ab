#!/bin/sh
# Makes a private CA, a router certificate and one client certificate per tsnav role, with openssl.
#
#   sh deploy/tls/make-certs.sh [OUT_DIR] [ROUTER_NAME_OR_IP ...]
#   sh deploy/tls/make-certs.sh deploy/tls/certs 192.0.2.10 router.lab
#
# OUT_DIR defaults to deploy/tls/certs. Each ROUTER_NAME_OR_IP (default: localhost 127.0.0.1) goes
# into the router certificate's subjectAltName: list every name or address clients put in
# `--connect tls/NAME:7447`, since they check it (verify_name_on_connect). Client certificates carry
# their role as the common name (CN=sim, ...), which the router's access control can match
# (cert_common_names). Keys are ECDSA P-256 in PKCS#8; certificates last DAYS (default 825) days.
# Keep ca-key.pem offline: whoever holds it can mint certificates the router accepts.
set -eu

OUT=${1:-deploy/tls/certs}
[ $# -gt 0 ] && shift
[ $# -eq 0 ] && set -- localhost 127.0.0.1
DAYS=${DAYS:-825}
ROLES=${ROLES:-"sim perception planner judge llm navigator evaluator monitor dashboard"}

command -v openssl >/dev/null 2>&1 || { echo "make-certs.sh: openssl is not installed" >&2; exit 1; }
mkdir -p "$OUT"
umask 077

key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1"; }

# the subjectAltName list: IP:... for addresses, DNS:... for names
SAN=""
for name in "$@"; do
    case "$name" in
        *[!0-9.]* ) case "$name" in *:*) entry="IP:$name" ;; *) entry="DNS:$name" ;; esac ;;
        * ) entry="IP:$name" ;;
    esac
    SAN="${SAN:+$SAN,}$entry"
done

# 1. the CA
if [ ! -f "$OUT/ca.pem" ]; then
    key "$OUT/ca-key.pem"
    openssl req -x509 -new -key "$OUT/ca-key.pem" -sha256 -days "$DAYS" -subj "/CN=tsnav CA" \
        -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
        -out "$OUT/ca.pem"
fi

# sign NAME CN EXTFILE: NAME-key.pem and NAME.pem signed by the CA
sign() {
    key "$OUT/$1-key.pem"
    openssl req -new -key "$OUT/$1-key.pem" -subj "/CN=$2" -out "$OUT/$1.csr"
    openssl x509 -req -in "$OUT/$1.csr" -CA "$OUT/ca.pem" -CAkey "$OUT/ca-key.pem" -CAcreateserial \
        -sha256 -days "$DAYS" -extfile "$3" -out "$OUT/$1.pem" 2>/dev/null
    rm -f "$OUT/$1.csr"
}

EXT="$OUT/.ext"
trap 'rm -f "$EXT"' EXIT

# 2. the router: a server (and client, for router-to-router links) certificate naming its addresses
printf 'basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\nsubjectAltName=%s\n' \
    "$SAN" >"$EXT"
sign router router "$EXT"

# 3. one client certificate per role
printf 'basicConstraints=CA:FALSE\nkeyUsage=critical,digitalSignature,keyEncipherment\nextendedKeyUsage=clientAuth\nsubjectAltName=DNS:%s\n' \
    "tsnav-client" >"$EXT"
for role in $ROLES; do
    sign "$role" "$role" "$EXT"
done

chmod 644 "$OUT"/*.pem
chmod 600 "$OUT"/*-key.pem
echo "wrote $OUT: ca.pem, router.pem (subjectAltName $SAN), and a certificate per role: $ROLES"
for f in router $ROLES; do openssl verify -CAfile "$OUT/ca.pem" "$OUT/$f.pem" >/dev/null; done
echo "every certificate verifies against ca.pem"
