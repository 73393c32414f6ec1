#!/usr/bin/env bash
# Checks deploy/ as far as a machine without a Docker engine or a Kubernetes cluster allows
# (CI runs it through ctest: tests/deploy). Fast (well under a minute on 2 cores):
#   1. every YAML file parses and passes yamllint (deploy/.yamllint);
#   2. the Kubernetes manifests pass check_manifests.py (the fields Kubernetes 1.27+
#      requires, references that must resolve), and its self-test rejects broken copies;
#      when a kubectl with kustomize is installed, both kustomizations also render;
#   3. both Dockerfiles use only what dockerfile_chroot.py runs, their COPY sources exist;
#   4. shellcheck passes on every shell script in deploy/, tools/ and the sbatch script;
#   5. the Slurm script serves mutual TLS and trains a toy job on loopback with a stand-in
#      srun (slurm/test);
#   6. the manifests' mutual TLS on loopback: make-certs.sh's certificates, the coordinator
#      with coordinator.yaml's args, the probes' plaintext health port (k8s/test).
# A missing tool is a failure, not a skip (tools/install-deps.sh installs them).
#   deploy/check.sh [--bin DIR]            # DIR: the four binaries (default build/bin)
#   deploy/check.sh --chroot [--runtime-only]  # also docker/chroot-build-check.sh (heavy)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="$root/build/bin"
chroot=0
runtime_only=0
while [ $# -gt 0 ]; do
  case "$1" in
    --bin) bin="$2"; shift ;;
    --chroot) chroot=1 ;;
    --runtime-only) runtime_only=1 ;;
    *) echo "deploy/check.sh: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
cd "$root"
t0=$(date +%s)
step() { echo "== deploy/check.sh: $*"; }

missing=()
for t in yamllint shellcheck /usr/bin/python3; do
  command -v "$t" > /dev/null || missing+=("$t")
done
/usr/bin/python3 -c 'import yaml, grpc' 2> /dev/null || missing+=("python3-yaml/python3-grpcio")
for b in noctua noctua-coordinator noctua-worker; do
  [ -x "$bin/$b" ] || missing+=("$bin/$b")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "deploy/check.sh: missing: ${missing[*]} (tools/install-deps.sh installs the tools)" >&2
  exit 1
fi

step "1/6 YAML: parse + yamllint"
mapfile -t yamls < <(find deploy -name '*.yaml' -o -name '*.yml' -o -name .yamllint | sort)
/usr/bin/python3 - "${yamls[@]}" <<'PY'
import sys, yaml
for f in sys.argv[1:]:
    docs = [d for d in yaml.safe_load_all(open(f)) if d is not None]
    assert docs, f"{f}: no YAML document"
print(f"{len(sys.argv) - 1} YAML files parse")
PY
yamllint --strict -c deploy/.yamllint "${yamls[@]}"

step "2/6 Kubernetes manifests: structural check"
/usr/bin/python3 deploy/check_manifests.py deploy/k8s/base deploy/k8s/training
/usr/bin/python3 deploy/check_manifests.py --self-test deploy/k8s/base deploy/k8s/training | tail -n 1
if kubectl kustomize --help > /dev/null 2>&1; then
  # Render as `kubectl apply -k` would, with a throw-away token in a copy of the tree.
  tmp="$(mktemp -d)"
  trap 'rm -rf "$tmp"' EXIT
  cp -r deploy/k8s "$tmp/"
  for t in token worker-token localize-token admin-token; do echo "check-$t" > "$tmp/k8s/base/secrets/$t"; done
  "$tmp/k8s/make-certs.sh" "$tmp/k8s/base/secrets/tls" > /dev/null
  for k in base training; do
    kubectl kustomize "$tmp/k8s/$k" > "$tmp/$k.yaml"
  done
  /usr/bin/python3 - "$tmp/base.yaml" "$tmp/training.yaml" <<'PY'
import sys, yaml
kinds = {}
for f in sys.argv[1:]:
    for d in yaml.safe_load_all(open(f)):
        if d:
            kinds.setdefault(d["kind"], []).append(d["metadata"]["name"])
            assert d["kind"] == "Namespace" or d["metadata"].get("namespace") == "noctua", d["metadata"]
want = {"Namespace": 1, "PersistentVolumeClaim": 2, "Deployment": 2, "Service": 2,
        "ConfigMap": 2, "Secret": 2, "Job": 1}
got = {k: len(v) for k, v in kinds.items()}
assert got == want, (got, want)
print("kubectl kustomize: both kustomizations render:", ", ".join(f"{v} {k}" for k, v in sorted(got.items())))
PY
else
  echo "(no kubectl with kustomize here: rendering not checked; the structural check covers the files)"
fi

step "3/6 Dockerfiles"
/usr/bin/python3 deploy/docker/dockerfile_chroot.py --check . deploy/docker/cpu.Dockerfile \
  deploy/docker/gpu.Dockerfile

step "4/6 shellcheck"
# tools/*.sh: the top level only (subfolders hold work in progress of others).
mapfile -t scripts < <({ find deploy -name '*.sh'; find tools -maxdepth 1 -name '*.sh'
                         echo deploy/slurm/noctua-train.sbatch; } | sort)
shellcheck "${scripts[@]}"
echo "${#scripts[@]} shell scripts pass shellcheck"

step "5/6 Slurm script on loopback (stand-in srun, toy-regression, 2 workers)"
deploy/slurm/test/run-local.sh "$bin"

step "6/6 mutual TLS of the manifests on loopback"
deploy/k8s/test/tls-loopback.sh "$bin"

if [ "$chroot" = 1 ]; then
  step "extra: the CPU image's stages in a debootstrap chroot"
  chroot_args=()
  [ "$runtime_only" = 1 ] && chroot_args+=(--runtime-only --bin "$bin")
  deploy/docker/chroot-build-check.sh "${chroot_args[@]}"
fi
echo "deploy/check.sh: all checks passed in $(( $(date +%s) - t0 )) s"
