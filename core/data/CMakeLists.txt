# core/data: images, the UTIAS layout, samples and manifests, stereo disparity, loading.
# The renderer lives in core/data/synth with its own CMakeLists.
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/synth/CMakeLists.txt)
  add_subdirectory(synth)
endif()
