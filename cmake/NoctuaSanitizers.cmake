# NOCTUA_SANITIZE=ON builds everything with ASan + UBSan. libtorch itself is not built with
# them, so a sanitizer build is meant with NOCTUA_WITH_TORCH=OFF (the torch-free tests).
if(NOCTUA_SANITIZE)
  set(_san -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_compile_options(${_san})
  add_link_options(${_san})
  if(NOCTUA_WITH_TORCH)
    message(WARNING "NOCTUA_SANITIZE with NOCTUA_WITH_TORCH: libtorch is not sanitizer-clean; "
                    "configure with -DNOCTUA_WITH_TORCH=OFF for the sanitizer test run")
  endif()
endif()

# noctua_sanitizer_optimize(<target>...): -O1 for targets whose tests spend minutes in -O0 Eigen
# code under the sanitizers (the synthetic-world renderer and its tests: 287 s -> 0.1 s for one
# of them). Everything else stays -O0, which compiles in half the time. A no-op without
# NOCTUA_SANITIZE.
function(noctua_sanitizer_optimize)
  if(NOCTUA_SANITIZE)
    foreach(t ${ARGN})
      target_compile_options(${t} PRIVATE -O1)
    endforeach()
  endif()
endfunction()
