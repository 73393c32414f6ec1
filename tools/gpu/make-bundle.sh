#!/usr/bin/env bash
# Packs what a CUDA build of Noctua needs on the GPU machine, which has CUDA, NCCL, PyTorch
# (libtorch), CMake and ninja but no apt: ../shared/tools/make-gpu-sysroot.sh (gRPC, protobuf,
# abseil, spdlog, fmt, Eigen, OpenCV core/imgproc/calib3d/features2d) plus the header-only and
# image libraries it leaves out (nlohmann_json, CLI11, libpng, libjpeg-turbo), and the synth
# world's texture photographs. Run here, after
# tools/install-deps.sh:
#   tools/gpu/make-bundle.sh [OUT_DIR]      # default: .gpu/ (git-ignored; ~35 MB)
# The device call then carries OUT_DIR and runs tools/gpu/build.sh (docs/gpu.md).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-$root/.gpu}"
sysroot_script="${NOCTUA_GPU_SYSROOT_SCRIPT:-$root/../shared/tools/make-gpu-sysroot.sh}"
mkdir -p "$out"
bash "$sysroot_script" "$out/sysroot.tgz"

S=$(mktemp -d)
trap 'rm -rf "$S"' EXIT
L=/usr/lib/x86_64-linux-gnu
mkdir -p "$S/usr/include/x86_64-linux-gnu" "$S/usr/lib/x86_64-linux-gnu" "$S/usr/share/cmake"
cp -a /usr/include/nlohmann /usr/include/CLI "$S/usr/include/"
cp -a /usr/share/cmake/nlohmann_json /usr/share/cmake/CLI11 "$S/usr/share/cmake/"
cp -a /usr/include/png.h /usr/include/pngconf.h /usr/include/pnglibconf.h "$S/usr/include/"
cp -a /usr/include/jpeglib.h /usr/include/jmorecfg.h /usr/include/jerror.h "$S/usr/include/"
cp -a /usr/include/x86_64-linux-gnu/jconfig.h "$S/usr/include/x86_64-linux-gnu/"
cp -a $L/libpng16.so* $L/libpng.so $L/libjpeg.so* "$S/usr/lib/x86_64-linux-gnu/" 2>/dev/null || true
# The synth world's texture photographs (docs/synth.md), so the GPU machine renders the same
# world as here: every file core/data/synth/texture_library.cc names, as /opt/sys/photos/.
mkdir -p "$S/photos/opencv" "$S/photos/skimage"
grep -oE '\{"[A-Za-z0-9_]+\.(jpg|png)", (true|false)' "$root/core/data/synth/texture_library.cc" |
  sort -u | while IFS='"' read -r _ name rest; do
    if [[ "$rest" == *true ]]; then
      cp /usr/lib/python3/dist-packages/skimage/data/"$name" "$S/photos/skimage/"
    else
      cp /usr/share/doc/opencv-doc/examples/data/"$name" "$S/photos/opencv/"
    fi
  done
tar -C "$S" -czf "$out/extra.tgz" .
du -sh "$out"/*.tgz
