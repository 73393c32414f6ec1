# core/: the library. No gRPC, no protobuf, no process globals.

add_library(noctua_util
  util/status.cc
  util/json_fields.cc
  util/files.cc
  util/paths.cc
  util/cancellation.cc
  util/logging.cc)
target_include_directories(noctua_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(noctua_util PUBLIC fmt::fmt spdlog::spdlog PRIVATE nlohmann_json::nlohmann_json)
noctua_target_warnings(noctua_util)

add_library(noctua_geometry
  geometry/se3.cc
  geometry/stereo_camera.cc
  geometry/frames.cc
  geometry/camera_options.cc
  geometry/svd_pose.cc
  geometry/ransac.cc
  geometry/stereo_refine.cc
  geometry/path_errors.cc
  geometry/simulated_matches.cc
  geometry/sun.cc)
target_link_libraries(noctua_geometry PUBLIC noctua_util Eigen3::Eigen)
noctua_target_warnings(noctua_geometry)
noctua_sanitizer_optimize(noctua_geometry)

add_library(noctua_config
  config/config.cc
  config/command_line.cc
  train/train_options.cc
  train/sharding.cc)
target_link_libraries(noctua_config PUBLIC noctua_geometry noctua_util CLI11::CLI11)
noctua_target_warnings(noctua_config)

if(NOCTUA_WITH_TORCH)
  add_library(noctua_geometry_torch geometry/svd_pose_torch.cc)
  target_link_libraries(noctua_geometry_torch PUBLIC noctua_util ${TORCH_LIBRARIES})
  target_include_directories(noctua_geometry_torch SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_geometry_torch)
endif()

# Modules added by later pieces register themselves here.
foreach(_module data models inference train localize features)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${_module}/CMakeLists.txt)
    add_subdirectory(${_module})
  endif()
endforeach()
