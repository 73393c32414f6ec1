# core/features: SURF (written here: Debian's OpenCV has none), the SIFT/ORB references from
# OpenCV features2d, ratio-test matching and the classical stereo localization pipeline; plus the
# dense, differentiable SURF responses (torch) of the TransNet + SURF loss.

add_library(noctua_features
  integral_image.cc
  surf_filters.cc
  surf_detector.cc
  surf_descriptor.cc
  surf.cc
  feature_matching.cc
  classical_stereo.cc
  classical_localizer.cc)
target_link_libraries(noctua_features
  PUBLIC noctua_geometry noctua_util Eigen3::Eigen opencv_core
  PRIVATE noctua_data opencv_imgproc opencv_calib3d opencv_features2d)
target_include_directories(noctua_features SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
noctua_target_warnings(noctua_features)
noctua_sanitizer_optimize(noctua_features)

if(NOCTUA_WITH_TORCH)
  add_library(noctua_features_torch dense_surf_torch.cc)
  target_link_libraries(noctua_features_torch PUBLIC noctua_util ${TORCH_LIBRARIES})
  target_include_directories(noctua_features_torch SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_features_torch)
endif()
