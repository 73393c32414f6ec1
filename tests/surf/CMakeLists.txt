add_library(noctua_surf_test_scene STATIC synthetic_scene.cc)
target_link_libraries(noctua_surf_test_scene PUBLIC noctua_geometry opencv_core Eigen3::Eigen)
target_include_directories(noctua_surf_test_scene SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
noctua_target_warnings(noctua_surf_test_scene)

noctua_add_test(surf_test
  SOURCES surf_filters_test.cc surf_detector_test.cc surf_descriptor_test.cc
          feature_matching_test.cc classical_localizer_test.cc
  LIBS noctua_features noctua_surf_test_scene opencv_imgproc
  TIMEOUT 120)
noctua_sanitizer_optimize(surf_test)

if(NOCTUA_WITH_TORCH)
  noctua_add_test(surf_torch_test
    SOURCES dense_surf_torch_test.cc
    LIBS noctua_features_torch noctua_features noctua_surf_test_scene
    TIMEOUT 120)
endif()
