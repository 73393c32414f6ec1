#!/usr/bin/env bash
# Runs cpu.Dockerfile's stages for real in debootstrap chroots (Debian bookworm), without a
# Docker engine (dockerfile_chroot.py interprets the Dockerfile), then checks the runtime
# stage as the image would run: as its non-root user, every binary resolves its libraries
# and answers --help, the coordinator serves grpc.health.v1 and answers `noctua job list`,
# and the localizer (SIFT, no checkpoint) serves its health. Needs root (chroot, mount) and
# the network to Debian's mirror. Heavy: the build stage installs every build dependency and
# builds the whole tree; run it niced. Not part of CI by default (deploy/check.sh --chroot
# runs it).
#
#   deploy/docker/chroot-build-check.sh                 # both stages, full build
#   deploy/docker/chroot-build-check.sh --runtime-only  # runtime stage with build/bin's binaries
#   options: --work DIR (default /var/tmp/noctua-chroot), --jobs N (default 2),
#            --warm-ccache DIR (seed the build's ccache mount from DIR, e.g. ~/.cache/ccache),
#            --bin DIR (--runtime-only: the binaries, default build/bin), --keep (keep roots)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
work=/var/tmp/noctua-chroot
jobs=2
runtime_only=0
warm_ccache=""
bin="$root/build/bin"
keep=0
mirror="${NOCTUA_DEBIAN_MIRROR:-http://deb.debian.org/debian}"
while [ $# -gt 0 ]; do
  case "$1" in
    --runtime-only) runtime_only=1 ;;
    --work) work="$2"; shift ;;
    --jobs) jobs="$2"; shift ;;
    --warm-ccache) warm_ccache="$2"; shift ;;
    --bin) bin="$2"; shift ;;
    --keep) keep=1 ;;
    *) echo "chroot-build-check: unknown argument $1" >&2; exit 2 ;;
  esac
  shift
done
[ "$(id -u)" -eq 0 ] || { echo "chroot-build-check: needs root (chroot, mount)" >&2; exit 1; }
for t in debootstrap chroot mount /usr/bin/python3; do
  command -v "$t" > /dev/null || { echo "chroot-build-check: $t is missing" >&2; exit 1; }
done
mkdir -p "$work"
say() { echo "[chroot-build-check $(date +%T)] $*"; }
t_start=$(date +%s)

# ---- the base image: debootstrap minbase, made once and reused ---------------------------
base="$work/base-bookworm"
if [ ! -e "$base/.complete" ]; then
  say "debootstrap --variant=minbase bookworm -> $base"
  rm -rf --one-file-system "$base.partial"
  debootstrap --variant=minbase bookworm "$base.partial" "$mirror" > "$work/debootstrap.log" 2>&1 \
    || { tail -n 20 "$work/debootstrap.log"; exit 1; }
  rm -rf --one-file-system "$base"; mv "$base.partial" "$base"; touch "$base/.complete"
fi

# ---- the Dockerfile's stages --------------------------------------------------------------
args=(--file "$root/deploy/docker/cpu.Dockerfile" --context "$root" --work "$work"
      --image "debian:bookworm=$base" --image "debian:bookworm-slim=$base"
      --build-arg "NOCTUA_JOBS=$jobs")
if [ "$runtime_only" = 1 ]; then
  # The build stage's product, /out/bin, from an existing build (stripped as the stage does).
  pre="$work/prebuilt-build"
  rm -rf --one-file-system "$pre"; mkdir -p "$pre/out/bin"
  for b in noctua noctua-coordinator noctua-worker noctua-localizer; do
    objcopy --strip-debug "$bin/$b" "$pre/out/bin/$b"
  done
  args+=(--prebuilt "build=$pre")
else
  # The tree where the warm cache's entries were compiled, so ccache can hit (ccache keys
  # on absolute paths); without a warm cache any path would do.
  args+=(--build-arg "NOCTUA_SRC=$root" --cache "/root/.cache/ccache=$work/ccache")
  if [ -n "$warm_ccache" ] && [ ! -e "$work/ccache/.seeded" ]; then
    say "seeding the ccache mount from $warm_ccache"
    rm -rf --one-file-system "$work/ccache"; mkdir -p "$work/ccache"
    cp -a "$warm_ccache/." "$work/ccache/"; touch "$work/ccache/.seeded"
  fi
fi
say "dockerfile_chroot.py ${args[*]}"
/usr/bin/python3 "$root/deploy/docker/dockerfile_chroot.py" "${args[@]}"
t_built=$(date +%s)

# ---- the runtime stage, as the image runs -------------------------------------------------
rt="$work/stages/runtime"
user=$(/usr/bin/python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["user"])' \
         "$work/stages/runtime.json")
mounted=()
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  for ((i=${#mounted[@]}-1; i>=0; i--)); do umount -R -l "${mounted[$i]}" 2>/dev/null || true; done
  # --one-file-system: never into a bind mount that failed to come off.
  if [ "$keep" = 0 ] && [ "$runtime_only" = 0 ]; then rm -rf --one-file-system "$work/stages/build"; fi
}
trap cleanup EXIT
mount -t proc proc "$rt/proc"; mounted+=("$rt/proc")
mount --rbind /dev "$rt/dev"; mounted+=("$rt/dev")
# As the image's user, with its environment. An array, not a function: a backgrounded
# function would be a subshell, and $! its pid rather than the server's.
in_image=(chroot --userspec="$user" "$rt" /usr/bin/env -i PATH=/usr/local/bin:/usr/bin:/bin
          HOME=/var/lib/noctua MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736)
say "runtime stage: user $user, $(du -sh --exclude=proc --exclude=dev "$rt" | cut -f1) on disk"
for b in noctua noctua-coordinator noctua-worker noctua-localizer; do
  if "${in_image[@]}" ldd "/usr/local/bin/$b" | grep -q "not found"; then
    "${in_image[@]}" ldd "/usr/local/bin/$b" | grep "not found" >&2
    echo "chroot-build-check: $b has unresolved libraries in the runtime stage" >&2; exit 1
  fi
  "${in_image[@]}" "/usr/local/bin/$b" --help > /dev/null
  say "$b: libraries resolved, --help ok"
done

tmp=/tmp/noctua-check
"${in_image[@]}" sh -c "rm -rf $tmp && mkdir -p $tmp"
"${in_image[@]}" noctua-coordinator --listen 127.0.0.1:0 --port-file $tmp/coordinator.port \
  --state-dir $tmp/state > "$work/coordinator.log" 2>&1 &
pids+=($!)
"${in_image[@]}" noctua-localizer --method sift --listen 127.0.0.1:0 --port-file $tmp/localizer.port \
  > "$work/localizer.log" 2>&1 &
pids+=($!)
for f in coordinator.port localizer.port state/token; do
  for _ in $(seq 1 300); do [ -s "$rt$tmp/$f" ] && break; sleep 0.1; done
  [ -s "$rt$tmp/$f" ] || { cat "$work"/*.log; echo "chroot-build-check: no $f" >&2; exit 1; }
done
cport=$(cat "$rt$tmp/coordinator.port"); lport=$(cat "$rt$tmp/localizer.port")
/usr/bin/python3 "$root/deploy/grpc_health.py" "127.0.0.1:$cport" --wait 30
/usr/bin/python3 "$root/deploy/grpc_health.py" "127.0.0.1:$lport" --wait 60
/usr/bin/python3 "$root/deploy/grpc_health.py" "127.0.0.1:$lport" --service noctua.v1.Localization
"${in_image[@]}" noctua job --coordinator "127.0.0.1:$cport" --token-file $tmp/state/token list --all
owner=$(stat -c %u "$rt$tmp/state/token")
[ "$owner" = "${user%%:*}" ] || { echo "chroot-build-check: token owned by $owner" >&2; exit 1; }
for p in "${pids[@]}"; do kill -TERM "$p"; done
for p in "${pids[@]}"; do wait "$p" || { echo "chroot-build-check: a server exited $?" >&2; exit 1; }; done
pids=()
say "servers stopped cleanly (SIGTERM, exit 0)"
t_end=$(date +%s)
mode=$([ "$runtime_only" = 1 ] && echo "runtime stage only" || echo "build + runtime stages")
say "ok ($mode): stages $((t_built - t_start)) s, runtime checks $((t_end - t_built)) s"
