# The results pipeline (tools/results/run.sh, docs/results.md) at its smoke scale: every
# Table 1 row trained for two steps and evaluated on both rendered worlds.
if(NOCTUA_WITH_TORCH)
  add_test(NAME results_smoke
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/results_smoke.sh ${PROJECT_SOURCE_DIR}
                   $<TARGET_FILE_DIR:noctua>)
  set_tests_properties(results_smoke PROPERTIES TIMEOUT 900 RUN_SERIAL TRUE)
endif()
