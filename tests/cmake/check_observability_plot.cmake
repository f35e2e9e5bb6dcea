# ctest helper: vmpp_sim --observability-plot writes a PNG of 3 s of the rosette corridor, and the
# plot script sets vmpp_lo's error on the same 3 s against it (--estimate, --reference); a lone
# --estimate is refused with a message.
file(REMOVE_RECURSE "${DIR}")
file(MAKE_DIRECTORY "${DIR}")
function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  if(rc)
    message(FATAL_ERROR "${ARGN} exited ${rc}:\n${out}\n${err}")
  endif()
endfunction()
include(${CMAKE_CURRENT_LIST_DIR}/require_png.cmake)
run(${SIM} --scene corridor --lidar rosette --duration 3 --observability ${DIR}/obs.csv
    --observability-plot ${DIR}/obs.png)
require_png(${DIR}/obs.png)
run(${LO} --scene corridor --lidar rosette --duration 3 --out ${DIR}/est.tum --reference-out ${DIR}/ref.tum)
run(/usr/bin/python3 ${SCRIPT} ${DIR}/obs.csv ${DIR}/with_error.png --estimate ${DIR}/est.tum --reference ${DIR}/ref.tum)
require_png(${DIR}/with_error.png)
execute_process(COMMAND /usr/bin/python3 ${SCRIPT} ${DIR}/obs.csv ${DIR}/x.png --estimate ${DIR}/est.tum
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc EQUAL 0 OR NOT "${err}" MATCHES "--estimate and --reference go together")
  message(FATAL_ERROR "a lone --estimate: exit ${rc}, ${err}")
endif()
message(STATUS "wrote both plots")
