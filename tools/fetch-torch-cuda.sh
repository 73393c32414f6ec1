#!/usr/bin/env bash
# Fetches the CUDA libtorch of PyPI's torch==2.11.0 (the GPU machine's version) once, unpacks
# its include/, lib/ and share/ under ~/.cache/noctua/ (or $NOCTUA_TORCH_CUDA_CACHE) and prints
# the unpacked torch directory. Used by tools/cuda-compile-check.sh and tools/gpu/prebuild.sh.
set -euo pipefail
cache="${NOCTUA_TORCH_CUDA_CACHE:-$HOME/.cache/noctua/torch-2.11.0-cuda}"
if [ ! -f "$cache/torch/share/cmake/Torch/TorchConfig.cmake" ]; then
  mkdir -p "$cache"
  python3 -m pip download --quiet --no-deps --only-binary=:all: --python-version 3.11 \
    --platform manylinux_2_28_x86_64 -d "$cache" torch==2.11.0 >&2
  (cd "$cache" && unzip -q -o torch-2.11.0-*.whl 'torch/include/*' 'torch/lib/*' 'torch/share/*')
  rm -f "$cache"/torch-2.11.0-*.whl
fi
echo "$cache/torch"
