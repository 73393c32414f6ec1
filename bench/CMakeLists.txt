# Benchmarks. Most use Google Benchmark; where it is missing (the GPU machine has no apt) those
# directories skip themselves and the rest (gpu/, localize_service/) still build.
find_package(benchmark QUIET)
if(NOT benchmark_FOUND)
  message(STATUS "Google Benchmark not found: building only the benchmarks that do without it")
endif()
file(GLOB _bench_dirs LIST_DIRECTORIES true ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(_d ${_bench_dirs})
  if(IS_DIRECTORY ${_d} AND EXISTS ${_d}/CMakeLists.txt)
    add_subdirectory(${_d})
  endif()
endforeach()
