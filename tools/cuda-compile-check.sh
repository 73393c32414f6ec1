#!/usr/bin/env bash
# Compiles the CUDA configuration's torch-API-sensitive translation units against the CUDA
# libtorch 2.11 of PyPI (the GPU machine's version), so that the GPU path cannot rot between
# GPU runs: c10d NCCL/Store, autograd hooks, Adam state, the models (the block matcher and
# activation recomputation included), the learned localizer, the training step, gpu_check's
# CUDA allocator statistics, the device synchronisation and stereo_bench. Objects only (a full
# CUDA build here takes ~40 min on 2 cores; docs/gpu.md has the full one). Needs the CUDA
# toolkit (nvcc, NCCL); without it
# this says so and exits 0, unless NOCTUA_REQUIRE_CUDA_CHECK=1.
#   tools/cuda-compile-check.sh [BUILD_DIR]      # default build-cuda-check/
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${1:-$root/build-cuda-check}"
cuda="${CUDA_HOME:-/usr/local/cuda}"
if [ ! -x "$cuda/bin/nvcc" ]; then
  echo "cuda-compile-check: no CUDA toolkit at $cuda: not checked"
  [ "${NOCTUA_REQUIRE_CUDA_CHECK:-0}" = 1 ] && exit 1
  exit 0
fi
T="$("$root/tools/fetch-torch-cuda.sh")"
# -O0: the question is whether they compile, and code generation is most of an -O3 compile.
cmake -S "$root" -B "$build" -G Ninja \
  -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_FLAGS_RELEASE="-O0 -DNDEBUG" \
  "-DCMAKE_PREFIX_PATH=$T;$T/share/cmake" -DProtobuf_INCLUDE_DIR=/usr/include \
  -DNOCTUA_WITH_NCCL=ON -DNOCTUA_WITH_GLOO=OFF -DNOCTUA_BUILD_TESTS=OFF -DNOCTUA_BUILD_BENCH=ON \
  -DCUDAToolkit_ROOT="$cuda" > "$build.configure.log" 2>&1 ||
  { tail -n 40 "$build.configure.log"; exit 1; }
objects=(
  worker/CMakeFiles/noctua_worker.dir/process_group.cc.o
  worker/CMakeFiles/noctua_worker.dir/rpc_store.cc.o
  worker/CMakeFiles/noctua_worker.dir/grad_reducer.cc.o
  core/inference/CMakeFiles/noctua_checkpoint.dir/module_state.cc.o
  core/models/CMakeFiles/noctua_models.dir/autocast.cc.o
  core/models/CMakeFiles/noctua_models.dir/device_sync.cc.o
  core/models/CMakeFiles/noctua_models.dir/featnet.cc.o
  core/models/CMakeFiles/noctua_models.dir/soft_matcher.cc.o
  core/models/CMakeFiles/noctua_models.dir/block_matching.cc.o
  core/models/CMakeFiles/noctua_models.dir/recompute.cc.o
  core/models/CMakeFiles/noctua_models.dir/xfeat.cc.o
  core/localize/CMakeFiles/noctua_localize.dir/xfeat_localizer.cc.o
  core/localize/CMakeFiles/noctua_localize.dir/learned_localizer.cc.o
  core/train/CMakeFiles/noctua_train.dir/training_step.cc.o
  core/inference/CMakeFiles/noctua_inference.dir/pair_inference.cc.o
  bench/gpu/CMakeFiles/gpu_check.dir/gpu_check.cc.o
  bench/geometry/CMakeFiles/stereo_bench.dir/stereo_bench.cc.o
)
ninja -C "$build" -j "${NOCTUA_JOBS:-$(nproc)}" "${objects[@]}"
echo "cuda-compile-check: ${#objects[@]} translation units compile against libtorch 2.11 (CUDA)"
