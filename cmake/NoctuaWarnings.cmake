# noctua_target_warnings(<target>): the warning set every project target builds with.
# Third-party headers come in as SYSTEM includes, so these apply to project code only.
function(noctua_target_warnings target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wshadow=local
                                           -Wnon-virtual-dtor -Wno-unused-parameter)
  if(NOCTUA_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
