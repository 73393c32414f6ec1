# tests/localize_service: the LocalizePair service (issue 6, docs/localization.md).

# Torch-free: request decoding/validation, metrics, the work queue (also run under sanitizers).
noctua_add_test(localization_convert_test
  SOURCES localization_convert_test.cc
  LIBS noctua_localization_convert noctua_data
  TIMEOUT 120)
noctua_add_test(match_batcher_test
  SOURCES match_batcher_test.cc
  LIBS noctua_localize_base
  TIMEOUT 120)
noctua_add_test(localizer_metrics_queue_test
  SOURCES metrics_and_queue_test.cc
  LIBS noctua_localizer_service
  TIMEOUT 120)

# The service on a real Localizer (core/localize needs torch for its learned methods).
if(TARGET noctua_localize)
  add_library(noctua_localize_service_testing STATIC test_pairs.cc service_harness.cc)
  target_link_libraries(noctua_localize_service_testing
    PUBLIC noctua_localizer_service noctua_localize noctua_surf_test_scene noctua_proto_convert
           noctua_data GTest::gtest)
  noctua_target_warnings(noctua_localize_service_testing)

  noctua_add_test(localization_service_test
    SOURCES localization_service_test.cc
    LIBS noctua_localize_service_testing noctua_remote_localizer
    TIMEOUT 300)

  # The binaries as a user runs them (server, CLI) and an independent Python client.
  add_executable(write_test_pair write_test_pair.cc)
  target_link_libraries(write_test_pair PRIVATE noctua_localize_service_testing)
  set_target_properties(write_test_pair PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  noctua_target_warnings(write_test_pair)
  noctua_add_test(localizer_binary_test
    SOURCES localizer_binary_test.cc
    LIBS noctua_localize_service_testing noctua_proto nlohmann_json::nlohmann_json
    TIMEOUT 300)
  target_compile_definitions(localizer_binary_test PRIVATE
    NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua>" NOCTUA_TEST_BIN_DIR="${CMAKE_BINARY_DIR}/tests")
  add_dependencies(localizer_binary_test noctua noctua-localizer write_test_pair)

  add_test(NAME localize_python_client
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/python_client_test.py
                   --proto-dir ${PROJECT_SOURCE_DIR}/proto --bin-dir $<TARGET_FILE_DIR:noctua>
                   --test-bin-dir ${CMAKE_BINARY_DIR}/tests)
  set_tests_properties(localize_python_client PROPERTIES TIMEOUT 300)
endif()

# The libFuzzer target for request decoding and validation. It is built only in a clang
# configuration with -DNOCTUA_FUZZ=ON (tools/test.sh's sanitizer tree, or the one that
# tools/fuzz-localize.sh makes); the script fails loudly without clang++ (never skips).
option(NOCTUA_FUZZ "Build the libFuzzer targets (clang only; see tools/fuzz-localize.sh)" OFF)
if(NOCTUA_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "NOCTUA_FUZZ needs clang (configure with -DCMAKE_CXX_COMPILER=clang++)")
  endif()
  add_executable(localize_request_fuzzer localize_request_fuzzer.cc)
  target_link_libraries(localize_request_fuzzer PRIVATE noctua_localization_convert)
  target_link_options(localize_request_fuzzer PRIVATE -fsanitize=fuzzer)
  add_executable(localize_fuzz_seeds localize_fuzz_seeds.cc)
  target_link_libraries(localize_fuzz_seeds PRIVATE noctua_localization_convert)
  set_target_properties(localize_request_fuzzer localize_fuzz_seeds
                        PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
  noctua_target_warnings(localize_request_fuzzer)
  noctua_target_warnings(localize_fuzz_seeds)
endif()
# The fuzzer runs from tools/test.sh (30 s after the sanitizer build's tests, in that build),
# not as a CTest here: registered in this build it compiled a clang tree of its own (463 s).
