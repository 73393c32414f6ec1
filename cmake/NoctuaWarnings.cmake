# noctua_target_warnings(<target>): the warning set every project target builds with.
# Third-party headers come in as SYSTEM includes, so these apply to project code only.
function(noctua_target_warnings target)
  # GCC's -Wshadow=local is clang's -Wshadow-uncaptured-local (the sanitizer build is clang).
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    set(shadow -Wshadow-uncaptured-local)
  else()
    set(shadow -Wshadow=local)
  endif()
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic ${shadow}
                                           -Wnon-virtual-dtor -Wno-unused-parameter)
  if(NOCTUA_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
