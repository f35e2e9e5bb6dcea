# ctest helper: build the libFuzzer target TARGET with CLANG in BIN and run it for SECONDS from the
# seed corpus in CORPUS (copied, so the repository's seeds stay as they are). A crash, a leak, a sanitizer
# report or an invariant violation (the target aborts) fails the test; libFuzzer writes the input to
# BIN/crash-* and it becomes a regression seed.
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SRC} -B ${BIN} -DCMAKE_CXX_COMPILER=${CLANG} -DVMPP_FUZZ=ON
                        -DVMPP_HEADER_CHECK=OFF -DVMPP_BUILD_TESTS=OFF -DVMPP_BUILD_EXAMPLES=OFF
                        -DVMPP_BUILD_BENCHMARKS=OFF -DVMPP_INSTALL=OFF
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "fuzz build: configure failed (${rc})")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${BIN} --target ${TARGET} RESULT_VARIABLE rc
                OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(rc)
  message(FATAL_ERROR "fuzz build failed (${rc}):\n${out}")
endif()
file(REMOVE_RECURSE ${BIN}/corpus_work)
file(COPY ${CORPUS}/ DESTINATION ${BIN}/corpus_work)
execute_process(COMMAND ${BIN}/tests/fuzz/${TARGET} -max_total_time=${SECONDS} -seed=1 -timeout=20
                        -rss_limit_mb=2048 ${BIN}/corpus_work
                WORKING_DIRECTORY ${BIN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
string(REGEX MATCH "Done [0-9]+ runs in [0-9]+ second\\(s\\)" _done "${err}")
message(STATUS "${TARGET}: ${_done}")
if(rc)
  message(FATAL_ERROR "the fuzzer found a failure (exit ${rc}); the input is in ${BIN}/crash-*:\n${err}")
endif()
