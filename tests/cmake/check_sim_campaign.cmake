# ctest helper: sim_campaign.py (PY, the script SCRIPT) runs APP on the first second of the simulated
# corridor for seeds 1-2 in two configurations that are the same settings spelt differently
# (--retry-inlier-ratio 0.8 is the default), so the paired comparison must find every seed equal;
# it must write one CSV row per run and the PNG. --standstill off: the corridor stands still for its
# first 2 s, and with the standstill test every scan of the first second would be static (ATE 0).
# The runs must align. The script runs from DIR with --out relative to it; the second configuration
# also writes each run's trajectory to a relative path, which must land in the run's scratch folder,
# not in DIR (where runs side by side would overwrite each other's).
file(REMOVE_RECURSE "${DIR}")
file(MAKE_DIRECTORY "${DIR}")
execute_process(COMMAND ${PY} ${SCRIPT} --app ${APP} --scene corridor --seeds 1-2 --common-args "--duration 1 --standstill off"
                        --config "plain=" --config "spelt=--retry-inlier-ratio 0.8 --out traj.tum" --out runs --plot runs/ate.png
                WORKING_DIRECTORY "${DIR}" RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
if(rc)
  message(FATAL_ERROR "sim_campaign.py exited ${rc}:\n${out}\n${err}")
endif()
if(EXISTS "${DIR}/traj.tum")
  message(FATAL_ERROR "a run wrote its --out traj.tum into the folder sim_campaign.py was started from")
endif()
set(DIR "${DIR}/runs")
if(NOT out MATCHES "\\| plain \\| corridor \\| spinning \\| 2 \\| 2 \\| 0\\.00[0-9]+ \\[-\\]")
  message(FATAL_ERROR "no summary row for 'plain' with 2 runs, both tracked:\n${out}")
endif()
if(NOT out MATCHES "\\| spelt \\| corridor \\| spinning \\| 2 \\| 0 \\| 0 \\| 2 \\| 1 \\| 1 \\|")
  message(FATAL_ERROR "the paired comparison of equal settings is not 0 better, 0 worse, 2 equal:\n${out}")
endif()
file(STRINGS "${DIR}/results.csv" _rows)
list(LENGTH _rows _n)
if(NOT _n EQUAL 5)
  message(FATAL_ERROR "results.csv: expected a header and 4 rows, got ${_n} lines")
endif()
list(FILTER _rows INCLUDE REGEX ",ok,")
list(LENGTH _rows _ok)
if(NOT _ok EQUAL 4)
  message(FATAL_ERROR "results.csv: expected 4 runs ok, got ${_ok}")
endif()
include(${CMAKE_CURRENT_LIST_DIR}/require_png.cmake)
require_png("${DIR}/ate.png")
message(STATUS "4 runs, the equal settings found equal, CSV and PNG written")
