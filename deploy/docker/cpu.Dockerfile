# syntax=docker/dockerfile:1.6
# The CPU image: Debian bookworm, built with the project's own scripts (tools/install-deps.sh,
# tools/build.sh), then only the four binaries and their run-time libraries in a slim stage
# that runs as a non-root user. Build from the repository root:
#   docker build -f deploy/docker/cpu.Dockerfile -t noctua:cpu .
# deploy/docker/chroot-build-check.sh runs these same steps in a debootstrap chroot (no
# Docker engine needed) and starts the binaries there.
ARG DEBIAN_RELEASE=bookworm

# ---- build: every build dependency, the whole tree, a release build without tests ----------
FROM debian:${DEBIAN_RELEASE} AS build
ARG NOCTUA_JOBS=
# Where the tree lives in the build stage (the chroot check may put it where a warm ccache
# expects it; any absolute path works).
ARG NOCTUA_SRC=/src
ENV DEBIAN_FRONTEND=noninteractive
# The install script alone first, so the dependency layer survives source changes.
COPY tools/install-deps.sh ${NOCTUA_SRC}/tools/install-deps.sh
RUN ${NOCTUA_SRC}/tools/install-deps.sh && rm -rf /var/lib/apt/lists/*
COPY . ${NOCTUA_SRC}
WORKDIR ${NOCTUA_SRC}
RUN --mount=type=cache,target=/root/.cache/ccache \
    NOCTUA_BUILD_DIR=${NOCTUA_SRC}/build NOCTUA_JOBS=${NOCTUA_JOBS:-$(nproc)} \
      tools/build.sh -DCMAKE_BUILD_TYPE=RelWithDebInfo -DNOCTUA_BUILD_TESTS=OFF -DNOCTUA_BUILD_BENCH=OFF \
    && mkdir -p /out/bin \
    && for b in noctua noctua-coordinator noctua-worker noctua-localizer; do \
         objcopy --strip-debug build/bin/$b /out/bin/$b; \
       done

# ---- runtime: the binaries, the libraries they link, a non-root user -----------------------
FROM debian:${DEBIAN_RELEASE}-slim AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY deploy/docker/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
    && grep -v '^#' /tmp/runtime-packages.txt | xargs apt-get install -y -qq --no-install-recommends \
    && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt
RUN groupadd --system --gid 10001 noctua \
    && useradd --system --uid 10001 --gid noctua --home-dir /var/lib/noctua --create-home \
         --shell /usr/sbin/nologin noctua
COPY --from=build /out/bin/ /usr/local/bin/
# glibc would otherwise hand torch's activation buffers back to the OS every step.
ENV MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=68719476736
USER 10001:10001
WORKDIR /var/lib/noctua
# coordinator, localizer, localizer metrics
EXPOSE 50051 50052 9102
CMD ["noctua", "--help"]
