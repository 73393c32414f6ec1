# The distributed training service (docs/distributed.md). The coordinator tests are torch-free
# (they also run in the sanitizer build); the worker and service tests need torch.
noctua_add_test(dist_coordinator_test
  SOURCES sharding_test.cc journal_test.cc job_store_test.cc coordinator_rpc_test.cc
  LIBS noctua_coordinator
  TIMEOUT 120)

if(NOCTUA_WITH_TORCH)
  noctua_add_test(dist_worker_test
    SOURCES worker_components_test.cc
    LIBS noctua_worker noctua_coordinator
    TIMEOUT 120)

  noctua_add_test(dist_service_test
    SOURCES service_test.cc service_harness.cc
    LIBS noctua_worker noctua_coordinator nlohmann_json::nlohmann_json
    TIMEOUT 240)
  target_compile_definitions(dist_service_test PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-worker>")
  add_dependencies(dist_service_test noctua-coordinator noctua-worker)

  # The joint TransNet + FeatNet model trained by two worker processes (tiny rendered data).
  noctua_add_test(dist_joint_test
    SOURCES joint_service_test.cc service_harness.cc
            ${PROJECT_SOURCE_DIR}/tests/support/tiny_dataset.cc
    LIBS noctua_worker noctua_coordinator noctua_train noctua_synth nlohmann_json::nlohmann_json
    TIMEOUT 600)
  target_compile_definitions(dist_joint_test PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-worker>")
  add_dependencies(dist_joint_test noctua-coordinator noctua-worker)

  noctua_add_test(dist_client_test
    SOURCES client_test.cc service_harness.cc
    LIBS noctua_worker noctua_coordinator nlohmann_json::nlohmann_json
    TIMEOUT 120)
  target_compile_definitions(dist_client_test PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-worker>")
  add_dependencies(dist_client_test noctua noctua-coordinator noctua-worker)
endif()
