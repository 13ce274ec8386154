#!/bin/sh
# Makes the TLS test's keys and certificates in $1 (fresh each run, nothing committed):
#   ca.pem/ca.key            the test CA
#   server.pem/server.key    signed by it, for 127.0.0.1 and localhost
#   client.pem/client.key    signed by it (mutual TLS)
#   other-ca.pem, other-client.pem/.key   a second CA and a client it signed (must be refused)
set -eu
d=$1
mkdir -p "$d"
cd "$d"
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:prime256v1 -out "$1" 2>/dev/null; }
ca() {  # ca NAME
  key "$1.key"
  openssl req -x509 -new -key "$1.key" -sha256 -days 2 -subj "/CN=equidiff test $1" -out "$1.pem"
}
leaf() {  # leaf NAME CA EXT
  key "$1.key"
  openssl req -new -key "$1.key" -subj "/CN=$1" -out "$1.csr"
  printf '%s\n' "$3" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA "$2.pem" -CAkey "$2.key" -CAcreateserial -days 2 -sha256 \
    -extfile "$1.ext" -out "$1.pem" 2>/dev/null
}
ca ca
ca other-ca
leaf server ca "subjectAltName=IP:127.0.0.1,DNS:localhost
extendedKeyUsage=serverAuth"
leaf client ca "extendedKeyUsage=clientAuth"
leaf other-client other-ca "extendedKeyUsage=clientAuth"
