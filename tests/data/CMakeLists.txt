noctua_add_test(data_test
  SOURCES
    test_dataset.cc
    image_codec_test.cc
    image_header_test.cc
    utias_layout_test.cc
    samples_test.cc
    disparity_test.cc
    sgbm_test.cc
  LIBS noctua_data opencv_imgproc)

if(NOCTUA_WITH_TORCH)
  noctua_add_test(data_loader_test
    SOURCES test_dataset.cc loader_test.cc
    LIBS noctua_data_torch)
endif()
