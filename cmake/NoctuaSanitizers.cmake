# NOCTUA_SANITIZE=ON builds everything with ASan + UBSan. libtorch itself is not built with
# them, so a sanitizer build is meant with NOCTUA_WITH_TORCH=OFF (the torch-free tests).
if(NOCTUA_SANITIZE)
  set(_san -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_compile_options(${_san})
  # -O1, as the ASan docs advise: -O0 Eigen code runs ~10x slower under the sanitizers and the
  # synthetic-world tests then crowd CI's time limit; -O1 keeps frames and line numbers usable.
  add_compile_options(-O1)
  add_link_options(${_san})
  if(NOCTUA_WITH_TORCH)
    message(WARNING "NOCTUA_SANITIZE with NOCTUA_WITH_TORCH: libtorch is not sanitizer-clean; "
                    "configure with -DNOCTUA_WITH_TORCH=OFF for the sanitizer test run")
  endif()
endif()
