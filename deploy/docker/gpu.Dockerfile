# syntax=docker/dockerfile:1.6
# The GPU image: libtorch (CUDA) from the PyTorch image's torch Python package, the rest as
# in the CPU image on Debian bookworm. Build from the repository root:
#   docker build -f deploy/docker/gpu.Dockerfile -t noctua-gpu .
#   docker build -f deploy/docker/gpu.Dockerfile --build-arg TORCH_TAG=2.11.0-cuda13.0-cudnn9 .
# Why not build on the PyTorch image itself: it is Ubuntu, whose libgrpc++-dev ships no
# usable CMake package for find_package(gRPC CONFIG) (22.04: none at all), while Debian's
# works and is what CI tests. So the PyTorch image is the source of torch (with the nvidia
# wheels it loads through $ORIGIN-relative RPATHs) and of the CUDA toolkit libtorch's CMake
# config needs; this is the configuration of the project's CUDA build (docs/gpu.md:
# NOCTUA_WITH_NCCL=ON, NOCTUA_WITH_GLOO=OFF: the PyPI libtorch has no gloo headers). Workers in this image run
# with --device cuda (NCCL); CPU workers use the CPU image.
ARG TORCH_TAG=2.11.0-cuda13.0-cudnn9
ARG DEBIAN_RELEASE=bookworm

# ---- torch: the torch package (+ its nvidia libraries) and the CUDA toolkit --------------
FROM pytorch/pytorch:${TORCH_TAG}-devel AS torch
RUN site="$(python -c 'import os, torch; print(os.path.dirname(os.path.dirname(torch.__file__)))')" \
    && prefix="$(python -c 'import torch.utils; print(torch.utils.cmake_prefix_path)')" \
    && mkdir -p /export/site \
    && cp -a "$site/torch" /export/site/ \
    && if [ -d "$site/nvidia" ]; then cp -a "$site/nvidia" /export/site/; fi \
    && echo "/opt/torch-site/${prefix#"$site"/}" > /export/site/cmake-prefix-path \
    && cp -a "$(readlink -f /usr/local/cuda)" /export/cuda

# ---- build --------------------------------------------------------------------------------
FROM debian:${DEBIAN_RELEASE} AS build
ARG NOCTUA_JOBS=
ENV DEBIAN_FRONTEND=noninteractive
# tools/install-deps.sh's build packages, without Debian's libtorch (torch comes from above)
# and the test-only ones.
RUN apt-get update -qq \
    && apt-get install -y -qq --no-install-recommends \
         build-essential cmake ninja-build ccache pkg-config git ca-certificates \
         libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler \
         libopencv-dev libeigen3-dev libspdlog-dev libfmt-dev \
         nlohmann-json3-dev libcli11-dev libpng-dev libjpeg-dev zlib1g-dev \
    && rm -rf /var/lib/apt/lists/*
COPY --from=torch /export/site /opt/torch-site
COPY --from=torch /export/cuda /usr/local/cuda
ENV PATH=/usr/local/cuda/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin
COPY . /src
WORKDIR /src
# As docs/gpu.md builds it: the prefix path holds the package's root and its cmake folder,
# Protobuf_INCLUDE_DIR keeps find_package(Protobuf) off the protobuf headers the wheel
# bundles, CMakeLists.txt finds Protobuf and gRPC before Torch.
RUN --mount=type=cache,target=/root/.cache/ccache \
    cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="/opt/torch-site/torch;$(cat /opt/torch-site/cmake-prefix-path)" \
      -DProtobuf_INCLUDE_DIR=/usr/include -DCUDAToolkit_ROOT=/usr/local/cuda \
      -DCMAKE_CUDA_COMPILER=/usr/local/cuda/bin/nvcc \
      -DNOCTUA_WITH_NCCL=ON -DNOCTUA_WITH_GLOO=OFF \
      -DNOCTUA_BUILD_TESTS=OFF -DNOCTUA_BUILD_BENCH=OFF \
    && ninja -C build -j "${NOCTUA_JOBS:-$(nproc)}" \
    && mkdir -p /out/bin /out/lib \
    && for b in noctua noctua-coordinator noctua-worker noctua-localizer; do \
         objcopy --strip-debug build/bin/$b /out/bin/$b; \
       done \
    && ldd /out/bin/* | awk '/=> \/usr\/local\/cuda/{print $3}' | sort -u | xargs -r cp -L -t /out/lib

# ---- runtime ------------------------------------------------------------------------------
FROM debian:${DEBIAN_RELEASE}-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY deploy/docker/runtime-packages.txt /tmp/runtime-packages.txt
# The CPU image's run-time packages less Debian's libtorch and its BLAS.
RUN apt-get update -qq \
    && grep -v -e '^#' -e '^libtorch' -e '^libopenblas' /tmp/runtime-packages.txt \
         | xargs apt-get install -y -qq --no-install-recommends \
    && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt
# The same path as in the build stage: the binaries' RPATH points into it.
COPY --from=torch /export/site /opt/torch-site
COPY --from=build /out/lib/ /opt/noctua/lib/
COPY --from=build /out/bin/ /usr/local/bin/
# CUDA runtime libraries the binaries link directly (copied from the toolkit), then torch's
# own; libcuda.so.1 comes from the host's driver (NVIDIA container toolkit).
RUN { echo /opt/noctua/lib; echo /opt/torch-site/torch/lib; ls -d /opt/torch-site/nvidia/*/lib 2>/dev/null; } \
      > /etc/ld.so.conf.d/noctua-torch.conf \
    && ldconfig \
    && if ldd /usr/local/bin/noctua-worker | grep 'not found' | grep -v libcuda.so; then exit 1; fi
RUN groupadd --system --gid 10001 noctua \
    && useradd --system --uid 10001 --gid noctua --home-dir /var/lib/noctua --create-home \
         --shell /usr/sbin/nologin noctua
ENV MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736 NCCL_DEBUG=WARN
USER 10001:10001
WORKDIR /var/lib/noctua
EXPOSE 50051 50052 9102
CMD ["noctua", "--help"]
