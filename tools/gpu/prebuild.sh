#!/usr/bin/env bash
# Builds the GPU machine's binaries HERE (no GPU needed) and packs them with the shared
# libraries they need from the bundle, so that a device call spends its time measuring
# instead of compiling (docs/gpu.md, "Prebuilt binaries"):
#   tools/gpu/prebuild.sh [BUILD_DIR] [OUT_FILE]
#     default BUILD_DIR build-gpu-prebuilt/, OUT_FILE .gpu/prebuilt.tar.xz
# It runs tools/gpu/build.sh against the CUDA libtorch 2.11 of PyPI (tools/fetch-torch-cuda.sh)
# and the bundle of tools/gpu/make-bundle.sh unpacked at /opt/sys, the path it has on the GPU
# machine, so the binaries link against exactly what that machine will load. The archive holds
# bin/, bench/ (stripped) and lib/ (the bundle's shared libraries that the binaries load);
# libtorch is not in it: the GPU machine's PyTorch provides it (tools/gpu/campaign.sh puts its
# lib/ on LD_LIBRARY_PATH). Needs tools/install-deps.sh and make-bundle.sh first; about 40 min
# on 2 cores.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${1:-$root/build-gpu-prebuilt}"
out="${2:-$root/.gpu/prebuilt.tar.xz}"
cuda="${CUDA_HOME:-/usr/local/cuda}"
[ -x "$cuda/bin/nvcc" ] || { echo "prebuild: no CUDA toolkit at $cuda" >&2; exit 1; }
torch="$("$root/tools/fetch-torch-cuda.sh")"
bins=(noctua noctua-localizer)
benches=(gpu_check localize_load_bench stereo_bench learning_curve prefetch_bench)
# libtorch_cuda.so needs cuSPARSELt, NVSHMEM and cuFile, which PyPI ships as separate wheels
# (present on the GPU machine, not here): the link may leave their symbols to load time.
NOCTUA_TORCH_ROOT="$torch" \
  NOCTUA_GPU_CMAKE_ARGS="-DCUDAToolkit_ROOT=$cuda -DCMAKE_EXE_LINKER_FLAGS=-Wl,--allow-shlib-undefined" \
  "$root/tools/gpu/build.sh" "$build" "${bins[@]}" "${benches[@]}"

stage="$(mktemp -d)"
trap 'rm -rf "$stage"' EXIT
mkdir -p "$stage/bin" "$stage/bench" "$stage/lib"
for b in "${bins[@]}"; do strip -o "$stage/bin/$b" "$build/bin/$b"; done
for b in "${benches[@]}"; do strip -o "$stage/bench/$b" "$build/bench/$b"; done
# The bundle's libraries that the binaries load (directly or through each other); ldd
# resolves them against /opt/sys as the GPU machine will.
sys_lib=/opt/sys/usr/lib/x86_64-linux-gnu
for f in "$stage"/bin/* "$stage"/bench/*; do
  LD_LIBRARY_PATH="$sys_lib:$torch/lib:$cuda/lib64" ldd "$f" |
    awk -v d="$sys_lib/" 'index($3, d) == 1 { print $3 }'
done | sort -u | while read -r lib; do cp -L "$lib" "$stage/lib/"; done
mkdir -p "$(dirname "$out")"
tar -C "$stage" -cJf "$out" .
echo "prebuild: $(du -h "$out" | cut -f1) in $out ($(ls "$stage/lib" | wc -l) bundle libraries)"
