noctua_add_test(geometry_test
  SOURCES se3_test.cc stereo_camera_test.cc svd_pose_test.cc ransac_test.cc path_errors_test.cc
          stereo_refine_test.cc
  LIBS noctua_geometry)
noctua_sanitizer_optimize(geometry_test)

if(NOCTUA_WITH_TORCH)
  noctua_add_test(geometry_torch_test
    SOURCES svd_pose_torch_test.cc
    LIBS noctua_geometry_torch noctua_geometry)
endif()
