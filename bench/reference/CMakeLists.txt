# bench/reference: the PyTorch-eager speed reference of the joint training step (README.md).
# Nothing to build. The smoke test runs one tiny CPU step with Debian's python3-torch, which
# tools/install-deps.sh installs (a dependency of python3-torchvision); it fails on a
# non-finite loss or when no pair survives the ground-truth outlier rejection.
if(NOCTUA_BUILD_TESTS AND NOCTUA_WITH_TORCH)
  add_test(NAME reference_step_smoke
           COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/joint_step.py
                   --device cpu --width 64 --height 48 --batch 1 --steps 1 --warmup 0
                   --require-pose)
  set_tests_properties(reference_step_smoke PROPERTIES TIMEOUT 120 LABELS "reference")
endif()
