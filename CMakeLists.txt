cmake_minimum_required(VERSION 3.22)
# Quick, the build type of tools/build.sh (the tests, CI, the demo): -O1 without debug info
# compiles a torch translation unit in half the time of RelWithDebInfo (training_step.cc:
# 25 s against 55 s here), and the tests' hot loops run in libtorch and OpenCV, which keep
# their own optimisation. Benchmark figures come from RelWithDebInfo or Release builds
# (docs/performance.md). Set before project(), which would otherwise create it empty.
set(CMAKE_CXX_FLAGS_QUICK "-O1 -DNDEBUG" CACHE STRING "C++ flags of the Quick build type")
project(noctua VERSION 0.1.0 LANGUAGES CXX)

# ---- Options ------------------------------------------------------------------------------
option(NOCTUA_WITH_TORCH "Build the torch-dependent parts (models, training, services)" ON)
option(NOCTUA_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(NOCTUA_WERROR "Treat compiler warnings in project code as errors" OFF)
option(NOCTUA_BUILD_TESTS "Build the GoogleTest suites" ON)
option(NOCTUA_BUILD_BENCH "Build the benchmarks in bench/" ON)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(NoctuaWarnings)
include(NoctuaSanitizers)

# ---- Dependencies -------------------------------------------------------------------------
# Protobuf and gRPC come before Torch: the CUDA libtorch's config otherwise defines protobuf
# targets of its own and the link fails with undefined protobuf symbols.
find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d features2d)
find_path(GLOO_INCLUDE_DIR gloo/allreduce.h)
if(NOCTUA_WITH_TORCH)
  find_package(Torch REQUIRED)
  # The CUDA libtorch from PyPI ships protobuf and fmt headers of its own (other versions) in
  # its include directory, which comes before the system's in every torch target; our
  # generated code needs the headers of the protoc that generated it, and spdlog those of the
  # fmt it was built with. A directory holding only links to the real google/ and fmt/
  # headers, searched first, restores the right ones.
  list(GET TORCH_INCLUDE_DIRS 0 _torch_include)
  get_target_property(_fmt_include fmt::fmt INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _fmt_include)
    set(_fmt_include "${Protobuf_INCLUDE_DIRS}")
  endif()
  list(GET _fmt_include 0 _fmt_include)
  set(_shadow "${CMAKE_BINARY_DIR}/system-include-first")
  foreach(_pair "google|${Protobuf_INCLUDE_DIRS}" "fmt|${_fmt_include}")
    string(REPLACE "|" ";" _pair "${_pair}")
    list(GET _pair 0 _name)
    list(GET _pair 1 _real)
    if(NOT _torch_include STREQUAL _real AND EXISTS "${_torch_include}/${_name}"
       AND EXISTS "${_real}/${_name}")
      file(MAKE_DIRECTORY "${_shadow}")
      file(CREATE_LINK "${_real}/${_name}" "${_shadow}/${_name}" SYMBOLIC)
      include_directories(BEFORE SYSTEM "${_shadow}")
      message(STATUS "libtorch ships ${_name}/ headers: using those in ${_real} first")
    endif()
  endforeach()
endif()
if(NOCTUA_BUILD_TESTS)
  find_package(GTest REQUIRED)
  enable_testing()
endif()

# ---- Project ------------------------------------------------------------------------------
add_subdirectory(proto)
add_subdirectory(core)
add_subdirectory(rpc)
add_subdirectory(client)
add_subdirectory(server)
add_subdirectory(worker)
if(NOCTUA_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(NOCTUA_BUILD_BENCH)
  add_subdirectory(bench)
endif()
