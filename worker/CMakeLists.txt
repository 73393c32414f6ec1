# worker/: noctua-worker and the worker library (docs/distributed.md).
option(NOCTUA_WITH_NCCL "Worker: the NCCL path for CUDA devices (needs a CUDA libtorch)" OFF)
option(NOCTUA_WITH_GLOO "Worker: the Gloo path for CPU workers (needs gloo's headers)" ON)
if(NOCTUA_WITH_TORCH)
  add_library(noctua_worker
    process_group.cc
    rpc_store.cc
    grad_reducer.cc
    heartbeat.cc
    toy_regression.cc
    model_registry.cc
    default_models.cc
    training_seams.cc
    worker.cc)
  target_link_libraries(noctua_worker
    PUBLIC noctua_checkpoint noctua_train noctua_config noctua_rpc noctua_proto
           noctua_proto_convert
           ${TORCH_LIBRARIES} gRPC::grpc++)
  target_include_directories(noctua_worker SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  # The c10d Gloo declarations are guarded by USE_C10D_GLOO (libtorch was built with it) and
  # need gloo's headers, which the CUDA libtorch from PyPI does not ship.
  if(NOCTUA_WITH_GLOO)
    if(NOT GLOO_INCLUDE_DIR)
      message(FATAL_ERROR "NOCTUA_WITH_GLOO: gloo headers not found (Debian: libgloo-dev)")
    endif()
    target_compile_definitions(noctua_worker PUBLIC NOCTUA_WITH_GLOO USE_C10D_GLOO)
  endif()
  if(NOCTUA_WITH_NCCL)
    target_compile_definitions(noctua_worker PUBLIC NOCTUA_WITH_NCCL USE_C10D_NCCL)
  endif()
  noctua_target_warnings(noctua_worker)
endif()

add_executable(noctua-worker worker_main.cc)
target_link_libraries(noctua-worker PRIVATE noctua_config noctua_rpc gRPC::grpc++)
if(NOCTUA_WITH_TORCH)
  target_link_libraries(noctua-worker PRIVATE noctua_worker)
  target_compile_definitions(noctua-worker PRIVATE NOCTUA_WORKER_WITH_TORCH)
endif()
noctua_target_warnings(noctua-worker)
