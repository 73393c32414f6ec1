# deploy/check.sh (issue 8): YAML + yamllint, the Kubernetes manifests' structural check and
# its self-test, the Dockerfiles, shellcheck, and the Slurm script on loopback with a
# stand-in srun training toy-regression on two workers. Needs noctua-worker (torch).
if(NOCTUA_WITH_TORCH)
  add_test(NAME deploy_check
           COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/check.sh --bin $<TARGET_FILE_DIR:noctua>)
  set_tests_properties(deploy_check PROPERTIES TIMEOUT 300)
endif()
