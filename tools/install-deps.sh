#!/usr/bin/env bash
# Installs the Debian packages Noctua builds and tests against. Idempotent: packages already
# present are skipped, so running it again costs one dpkg query.
#   tools/install-deps.sh            # build + test dependencies
#   NOCTUA_DEPS_EXTRA="pkg ..." tools/install-deps.sh   # add more (CI uses this for linters)
set -euo pipefail

pkgs=(
  build-essential cmake ninja-build ccache pkg-config git
  libtorch-dev libopenblas0-pthread
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libopencv-dev libeigen3-dev libspdlog-dev libfmt-dev libgloo-dev
  libgtest-dev libgmock-dev nlohmann-json3-dev libcli11-dev
  libpng-dev libjpeg-dev zlib1g-dev
  # noctua synth: Google Benchmark; texture photographs (docs/synth.md lists each and its licence)
  libbenchmark-dev opencv-doc python3-skimage
  # noctua-localizer tests (issue 6): an independent Python gRPC client, the libFuzzer build
  # (tools/fuzz-localize.sh), openssl for the TLS test's self-signed certificate
  python3-grpcio python3-grpc-tools clang libclang-rt-14-dev openssl
  # models: the VGG16 import test exports a torchvision VGG16 (tools/convert_vgg16.py)
  python3-torchvision
  # deploy/check.sh (issue 8): YAML and shell linters, the manifests' checker; debootstrap
  # for deploy/docker/chroot-build-check.sh (not run by CI)
  yamllint shellcheck python3-yaml debootstrap
  # tools/cuda-compile-check.sh: fetches PyPI's CUDA libtorch 2.11 and unpacks its headers
  unzip python3-pip
  # tools/results/report.py: error distributions and loss curves (docs/results.md)
  python3-matplotlib
)
# shellcheck disable=SC2206
pkgs+=(${NOCTUA_DEPS_EXTRA:-})

missing=()
for p in "${pkgs[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#pkgs[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${#missing[@]} packages: ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
echo "install-deps: done"
