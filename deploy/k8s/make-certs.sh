#!/usr/bin/env bash
# Writes the cluster's mutual-TLS material (docs/distributed.md, "Security") to
# deploy/k8s/base/secrets/tls/ (or DIR), where the base kustomization's secretGenerator
# reads what the pods mount:
#   ca.crt                      the cluster's own CA: every server and client trusts it;
#   coordinator.crt/.key        server certificate for noctua-coordinator (its Service names);
#   localizer.crt/.key          server certificate for noctua-localizer;
#   worker.crt/.key             client certificate of the training workers;
# and, not mounted by any pod, ca.key (to issue more) and client.crt/.key: the client
# certificate to hand to operators (`noctua job`) and robots (LocalizePair). The certificates
# say who may connect; the role tokens (make-token.sh) still say what each caller may do.
# Keeps existing files unless --force. EC P-256 keys, valid CERT_DAYS (default 825) days.
#   deploy/k8s/make-certs.sh [--force] [DIR] [NAMESPACE]
set -euo pipefail
force=0
if [ "${1:-}" = "--force" ]; then force=1; shift; fi
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
dir="${1:-$here/base/secrets/tls}"
ns="${2:-noctua}"
days="${CERT_DAYS:-825}"
command -v openssl > /dev/null || { echo "make-certs: needs openssl" >&2; exit 1; }
if [ -s "$dir/ca.crt" ] && [ "$force" = 0 ]; then
  echo "make-certs: $dir/ca.crt exists (--force replaces every certificate)"
  exit 0
fi
umask 077
mkdir -p "$dir"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

openssl req -x509 -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:P-256 \
  -keyout "$dir/ca.key" -out "$dir/ca.crt" -days "$days" -subj "/CN=noctua cluster CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  2> "$tmp/log" || { cat "$tmp/log" >&2; exit 1; }

# issue NAME USAGE [DNS names...]: NAME.key and NAME.crt signed by the CA; USAGE serverAuth or
# clientAuth.
issue() {
  local name="$1" usage="$2"; shift 2
  {
    echo "basicConstraints=critical,CA:FALSE"
    echo "keyUsage=critical,digitalSignature"
    echo "extendedKeyUsage=$usage"
    if [ $# -gt 0 ]; then
      local san="" d
      for d in "$@"; do san="${san:+$san,}DNS:$d"; done
      echo "subjectAltName=$san"
    fi
  } > "$tmp/$name.ext"
  if ! openssl req -new -nodes -newkey ec -pkeyopt ec_paramgen_curve:P-256 \
         -keyout "$dir/$name.key" -out "$tmp/$name.csr" -subj "/CN=noctua-$name" 2> "$tmp/log" ||
     ! openssl x509 -req -in "$tmp/$name.csr" -CA "$dir/ca.crt" -CAkey "$dir/ca.key" \
         -CAcreateserial -CAserial "$tmp/ca.srl" -days "$days" -extfile "$tmp/$name.ext" \
         -out "$dir/$name.crt" 2> "$tmp/log"; then
    cat "$tmp/log" >&2; exit 1
  fi
  echo "make-certs: wrote $dir/$name.crt"
}
# A Service is reached as NAME, NAME.NAMESPACE or NAME.NAMESPACE.svc(.cluster.local).
service_names() { echo "$1" "$1.$ns" "$1.$ns.svc" "$1.$ns.svc.cluster.local"; }
# shellcheck disable=SC2046  # one DNS name per word
issue coordinator serverAuth $(service_names noctua-coordinator)
# shellcheck disable=SC2046
issue localizer serverAuth $(service_names noctua-localizer)
issue worker clientAuth
issue client clientAuth
echo "make-certs: CA key in $dir/ca.key (keep it off the cluster)"
