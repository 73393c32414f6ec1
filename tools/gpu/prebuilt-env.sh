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

# World A's photographs from .gpu/extra.tgz into /opt/sys/photos (tools/results/run.sh looks
# there where the Debian packages are missing): without them world A renders procedural
# textures only, which the caller's log says.
prebuilt_photos() {
  if [ ! -d /opt/sys/photos ] && [ -f "$root/.gpu/extra.tgz" ]; then
    mkdir -p /opt/sys && tar -C /opt/sys -xzf "$root/.gpu/extra.tgz" ./photos ||
      echo "cannot unpack the photographs of .gpu/extra.tgz: world A will be procedural" >&2
  fi
}

# The ImageNet VGG16 of .gpu/vgg16_half.npz unpacked into DIR/vgg16_imagenet.ntf (once);
# prints its path, or nothing (the networks then start from seeded random weights).
prebuilt_vgg() {  # prebuilt_vgg DIR
  local vgg="$1/vgg16_imagenet.ntf" py=python3
  if [ ! -f "$vgg" ] && [ -f "$root/.gpu/vgg16_half.npz" ]; then
    "$py" -c 'import numpy, torch' 2>/dev/null || py=/usr/bin/python3
    "$py" "$root/tools/gpu/vgg16_half.py" unpack "$root/.gpu/vgg16_half.npz" "$vgg" >&2 ||
      echo "cannot unpack .gpu/vgg16_half.npz: seeded random VGG16" >&2
  fi
  [ -f "$vgg" ] && echo "$vgg"
}

# The pretrained rows' weights as carried in .gpu/ (each X.ntf, or X.half.npz from
# tools/gpu/vgg16_half.py pack: float16, half the size, so that a LightGlue's 48 MB fit the
# carry beside the archive; restored to float32, each weight rounded to float16) copied into
# DIR, which NOCTUA_WEIGHTS_DIR then names. Returns 1 when none is there.
prebuilt_weights() {  # prebuilt_weights DIR
  local dir="$1" py=python3 f found=1
  mkdir -p "$dir"
  "$py" -c 'import numpy, torch' 2>/dev/null || py=/usr/bin/python3
  for f in aliked.ntf aliked_lightglue.ntf disk.ntf disk_lightglue.ntf xfeat.ntf \
           xfeat_lighterglue.ntf; do
    if [ -f "$dir/$f" ]; then
      found=0
    elif [ -f "$root/.gpu/$f" ]; then
      cp "$root/.gpu/$f" "$dir/$f" && found=0
    elif [ -f "$root/.gpu/${f%.ntf}.half.npz" ]; then
      if "$py" "$root/tools/gpu/vgg16_half.py" unpack "$root/.gpu/${f%.ntf}.half.npz" \
           "$dir/$f" >&2; then
        found=0
      else
        echo "cannot unpack .gpu/${f%.ntf}.half.npz" >&2
      fi
    fi
  done
  return "$found"
}
