# Sourced by tools/gpu/results-prebuilt.sh and learning-prebuilt.sh: the prebuilt binaries
# of tools/gpu/prebuild.sh, unpacked once per machine, and the libraries they load.
# Reads root (the checkout), pre (where the binaries go) and device (cpu for a dry run).

# Unpacks .gpu/prebuilt.tar.xz into $pre unless it is there already; 1 with a message on
# stderr when there is neither.
prebuilt_unpack() {
  [ -x "$pre/bin/noctua" ] && return 0
  if [ ! -f "$root/.gpu/prebuilt.tar.xz" ]; then
    echo "no $pre/bin/noctua and no .gpu/prebuilt.tar.xz (tools/gpu/prebuild.sh)" >&2
    return 1
  fi
  mkdir -p "$pre" && tar -C "$pre" -xJf "$root/.gpu/prebuilt.tar.xz" ||
    { echo "cannot unpack .gpu/prebuilt.tar.xz" >&2; return 1; }
}

# On the GPU machine: the archive's libraries, the GPU sysroot's and those of the CUDA torch
# wheel (libtorch 2.11) first on LD_LIBRARY_PATH. Nothing for a CPU dry run, which runs a
# build of this machine.
prebuilt_library_path() {
  [ "$device" = cpu ] && return 0
  local torch_lib
  torch_lib="$(python3 -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')" ||
    { echo "no torch for python3: the CUDA libtorch is missing" >&2; return 1; }
  export LD_LIBRARY_PATH="$pre/lib:/opt/sys/usr/lib/x86_64-linux-gnu:$torch_lib:${LD_LIBRARY_PATH:-}"
}
