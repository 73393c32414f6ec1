#!/usr/bin/env bash
# Writes the cluster's shared token (32 random bytes, hex) to deploy/k8s/base/secrets/token,
# where the base kustomization's secretGenerator reads it. Keeps an existing token unless
# --force: every coordinator, worker, localizer and client must use the same one.
set -euo pipefail
out="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/base/secrets/token"
if [ -s "$out" ] && [ "${1:-}" != "--force" ]; then
  echo "make-token: $out exists (--force replaces it)"
  exit 0
fi
umask 077
od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > "$out"
echo "make-token: wrote $out"
