#!/usr/bin/env bash
# Writes the cluster's tokens, one per role (docs/distributed.md, "Security"), to
# deploy/k8s/base/secrets/: token (jobs: `noctua job`, submitting and cancelling),
# worker-token (the training workers), localize-token (the robots' LocalizePair) and
# admin-token (the localizer's ReloadModel, for operators), 32 random bytes as hex each, where
# the base kustomization's secretGenerator reads them. Keeps existing ones unless --force:
# every pod of a role must use the same one.
set -euo pipefail
dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/base/secrets"
umask 077
mkdir -p "$dir"
for name in token worker-token localize-token admin-token; do
  out="$dir/$name"
  if [ -s "$out" ] && [ "${1:-}" != "--force" ]; then
    echo "make-token: $out exists (--force replaces it)"
    continue
  fi
  od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > "$out"
  echo "make-token: wrote $out"
done
