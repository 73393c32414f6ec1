# core/data/synth: the day/night world renderer behind `noctua synth` (docs/synth.md).
add_library(noctua_synth
  texture.cc
  procedural_textures.cc
  texture_library.cc
  route.cc
  bvh.cc
  scene.cc
  world.cc
  trajectory.cc
  environment.cc
  renderer.cc
  sensor.cc
  synthesizer.cc
  preview.cc
  classical_check.cc)
target_link_libraries(noctua_synth
  PUBLIC noctua_data noctua_geometry noctua_util Eigen3::Eigen
  PRIVATE opencv_core opencv_imgproc opencv_features2d Threads::Threads)
noctua_target_warnings(noctua_synth)
noctua_sanitizer_optimize(noctua_synth)
