#!/usr/bin/env bash
# The manifests' mutual TLS on loopback (deploy/check.sh step 6): make-certs.sh's material,
# noctua-coordinator started with exactly the args of base/coordinator.yaml (paths moved under
# a temporary directory, the listen addresses onto loopback), then
#   - the kubelet's view: grpc.health.v1 in plaintext on the health port is SERVING;
#   - a caller with the operators' client certificate and the jobs token lists jobs, through
#     the coordinator's Service name (the workers' --tls-* args of training/workers.yaml);
#   - a caller without a client certificate, or in plaintext, is refused.
#   deploy/k8s/test/tls-loopback.sh BIN_DIR
set -euo pipefail
bin="$1"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)"
tmp="$(mktemp -d)"
pid=""
cleanup() { [ -n "$pid" ] && kill "$pid" 2> /dev/null; wait 2> /dev/null; rm -rf "$tmp"; }
trap cleanup EXIT
fail() { echo "tls-loopback: $*" >&2; [ -f "$tmp/coordinator.log" ] && tail -n 20 "$tmp/coordinator.log" >&2; exit 1; }

"$root/deploy/k8s/make-certs.sh" "$tmp/etc/tls" > /dev/null
mkdir -p "$tmp/etc/token" "$tmp/shared/data" "$tmp/shared/checkpoints" "$tmp/state"
od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > "$tmp/etc/token/token"
od -An -N32 -tx1 /dev/urandom | tr -d ' \n' > "$tmp/etc/token/worker-token"

# container ARGS of a manifest, one per line, with the pod's paths moved under $tmp.
manifest_args() {  # manifest_args FILE KIND
  /usr/bin/python3 - "$1" "$2" "$tmp" <<'PY'
import sys, yaml
path, kind, tmp = sys.argv[1:]
for doc in yaml.safe_load_all(open(path)):
    if doc and doc["kind"] == kind:
        for a in doc["spec"]["template"]["spec"]["containers"][0]["args"]:
            a = a.replace("/etc/noctua/", tmp + "/etc/").replace("/var/lib/noctua/state", tmp + "/state")
            print(a.replace("=/shared", "=" + tmp + "/shared"))
PY
}
mapfile -t args < <(manifest_args "$root/deploy/k8s/base/coordinator.yaml" Deployment)
for i in "${!args[@]}"; do
  case "${args[$i]}" in
    --listen=*) args[i]="--listen=127.0.0.1:0" ;;
    --health-listen=*) args[i]="--health-listen=127.0.0.1:0" ;;
  esac
done
printf '%s\n' "${args[@]}" | grep -q -- '--tls-client-ca=' || fail "coordinator.yaml asks for no client certificates"
"$bin/noctua-coordinator" "${args[@]}" --port-file "$tmp/port" --health-port-file "$tmp/health-port" \
  --log-level warn > "$tmp/coordinator.log" 2>&1 &
pid=$!
for _ in $(seq 100); do [ -s "$tmp/port" ] && [ -s "$tmp/health-port" ] && break; sleep 0.1; done
[ -s "$tmp/health-port" ] || fail "the coordinator did not start"
port="$(cat "$tmp/port")" health="$(cat "$tmp/health-port")"

/usr/bin/python3 "$root/deploy/grpc_health.py" "127.0.0.1:$health" --wait 10 --expect SERVING > /dev/null ||
  fail "the health port does not answer SERVING in plaintext"

# The workers' TLS args, as the manifest gives them; the Service name the certificate holds.
mapfile -t worker_tls < <(manifest_args "$root/deploy/k8s/training/workers.yaml" Job | grep -- '^--tls-')
[ "${#worker_tls[@]}" = 3 ] || fail "workers.yaml: expected --tls-ca, --tls-client-cert, --tls-client-key"
job=("$bin/noctua" job --coordinator "127.0.0.1:$port" --token-file "$tmp/etc/token/token"
     --tls-server-name noctua-coordinator --timeout 5)
"${job[@]}" "${worker_tls[@]}" list > /dev/null 2> "$tmp/err" ||
  fail "the workers' certificate was refused: $(cat "$tmp/err")"
"${job[@]}" --tls-ca "$tmp/etc/tls/ca.crt" --tls-client-cert "$tmp/etc/tls/client.crt" \
  --tls-client-key "$tmp/etc/tls/client.key" list > /dev/null 2> "$tmp/err" ||
  fail "the operators' client certificate was refused: $(cat "$tmp/err")"
if "${job[@]}" --tls-ca "$tmp/etc/tls/ca.crt" list > /dev/null 2>&1; then
  fail "a caller without a client certificate was served"
fi
if "$bin/noctua" job --coordinator "127.0.0.1:$port" --token-file "$tmp/etc/token/token" \
     --timeout 3 list > /dev/null 2>&1; then
  fail "a plaintext caller was served"
fi
echo "tls-loopback: health in plaintext on its own port; mutual TLS with the manifests' certificates on the main port"
