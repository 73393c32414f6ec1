# noctua_target_warnings(<target>): the warning set every project target builds with.
# Third-party headers come in as SYSTEM includes, so these apply to project code only.
function(noctua_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wnon-virtual-dtor
                                           -Wno-unused-parameter)
  # GCC's -Wshadow=local is clang's -Wshadow-uncaptured-local (the sanitizer build is clang).
  if(CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    target_compile_options(${target} PRIVATE -Wshadow-uncaptured-local)
  else()
    target_compile_options(${target} PRIVATE -Wshadow=local)
  endif()
  if(NOCTUA_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
