# core/data: images, the UTIAS layout, samples and manifests, stereo disparity, loading.
# The renderer lives in core/data/synth with its own CMakeLists.

# Torch-free: builds in every configuration, the sanitizer one included.
add_library(noctua_data
  image.cc
  image_codec.cc
  image_header.cc
  utias_layout.cc
  pose_graph.cc
  samples.cc
  sha256.cc
  manifest.cc
  disparity.cc
  sgbm.cc)
target_link_libraries(noctua_data
  PUBLIC noctua_geometry noctua_util
  PRIVATE PNG::PNG JPEG::JPEG opencv_core opencv_calib3d nlohmann_json::nlohmann_json)
noctua_target_warnings(noctua_data)

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/synth/CMakeLists.txt)
  add_subdirectory(synth)
endif()

# The loader yields torch tensors: only with torch.
if(NOCTUA_WITH_TORCH)
  add_library(noctua_data_torch loader.cc)
  target_link_libraries(noctua_data_torch PUBLIC noctua_data ${TORCH_LIBRARIES})
  target_include_directories(noctua_data_torch SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_data_torch)
endif()
