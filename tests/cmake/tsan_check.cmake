# ctest helper: compile tests/tsan/worker_pool_stress.cpp with ThreadSanitizer (CXX: clang++ when
# found, else the build's compiler) into BIN and run it; a wrong result or any ThreadSanitizer
# report fails the test. The pool is the one place where the odometry's threads meet.
file(MAKE_DIRECTORY ${BIN})
execute_process(COMMAND ${CXX} -std=c++17 -O1 -g -fsanitize=thread -pthread -I${SRC}/examples
                        ${SRC}/tests/tsan/worker_pool_stress.cpp -o ${BIN}/worker_pool_stress
                RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE out)
if(rc)
  message(FATAL_ERROR "ThreadSanitizer build failed (${rc}):\n${out}")
endif()
set(ENV{TSAN_OPTIONS} "halt_on_error=1:second_deadlock_stack=1")
execute_process(COMMAND ${BIN}/worker_pool_stress RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
message(STATUS "${out}")
if(rc OR err MATCHES "ThreadSanitizer")
  message(FATAL_ERROR "worker_pool_stress failed under ThreadSanitizer (exit ${rc}):\n${out}\n${err}")
endif()
