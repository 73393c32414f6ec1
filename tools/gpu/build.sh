#!/usr/bin/env bash
# The CUDA build of Noctua on the GPU machine (docs/gpu.md), in one command:
#   tools/gpu/build.sh [BUILD_DIR] [TARGET ...]
# Unpacks the bundle of tools/gpu/make-bundle.sh (.gpu/, carried by the device call) into
# /opt/sys, configures against the CUDA libtorch of the machine's PyTorch with NCCL on (Gloo
# off: that wheel ships no gloo headers), and builds the given targets (default: the four
# binaries, gpu_check, localize_load_bench and stereo_bench) with every core.
# NOCTUA_TORCH_ROOT names an unpacked torch package instead of the machine's PyTorch, and
# NOCTUA_GPU_CMAKE_ARGS adds configure arguments: tools/gpu/prebuild.sh uses both to run this
# same build here, without a GPU.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
build="${1:-$root/build-gpu}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(noctua noctua-coordinator noctua-worker noctua-localizer
                                     gpu_check localize_load_bench stereo_bench)
sys=/opt/sys
if [ ! -d "$sys/usr/lib/x86_64-linux-gnu" ]; then
  mkdir -p "$sys"
  for t in "$root/.gpu/sysroot.tgz" "$root/.gpu/extra.tgz"; do
    [ -f "$t" ] || { echo "gpu/build.sh: $t missing (run tools/gpu/make-bundle.sh and carry .gpu)" >&2; exit 1; }
    tar -C "$sys" -xzf "$t"
  done
fi
export PATH="$sys/usr/bin:$PATH"
export LD_LIBRARY_PATH="$sys/usr/lib/x86_64-linux-gnu:${LD_LIBRARY_PATH:-}"
if [ -n "${NOCTUA_TORCH_ROOT:-}" ]; then
  torch_cmake="$NOCTUA_TORCH_ROOT/share/cmake"
else
  torch_cmake="$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')"
fi
torch_root="$(cd "$torch_cmake/../.." && pwd)"
read -r -a extra_args <<< "${NOCTUA_GPU_CMAKE_ARGS:-}"
cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
  "-DCMAKE_PREFIX_PATH=$sys/usr;$sys/usr/lib/x86_64-linux-gnu/cmake;$torch_root;$torch_cmake" \
  -DProtobuf_ROOT="$sys/usr" -DProtobuf_INCLUDE_DIR="$sys/usr/include" \
  -DProtobuf_LIBRARY="$sys/usr/lib/x86_64-linux-gnu/libprotobuf.so" \
  -DProtobuf_PROTOC_EXECUTABLE="$sys/usr/bin/protoc" \
  -DOPENSSL_ROOT_DIR="$sys/usr" -DZLIB_ROOT="$sys/usr" \
  -DNOCTUA_WITH_NCCL=ON -DNOCTUA_WITH_GLOO=OFF -DNOCTUA_BUILD_TESTS=OFF -DNOCTUA_BUILD_BENCH=ON \
  -DTORCH_CUDA_ARCH_LIST=9.0 "${extra_args[@]}" > "$build.configure.log" 2>&1 || { tail -n 40 "$build.configure.log"; exit 1; }
ninja -C "$build" -j "$(nproc)" "${targets[@]}"
