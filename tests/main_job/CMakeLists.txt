# The README's main job end to end at its smallest (tools/main-job.sh): every binary, loopback.
if(NOCTUA_WITH_TORCH)
  add_test(NAME main_job_smoke
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/main_job_smoke.sh ${PROJECT_SOURCE_DIR}
                   $<TARGET_FILE_DIR:noctua>)
  set_tests_properties(main_job_smoke PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
endif()
