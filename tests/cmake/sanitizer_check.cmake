# ctest helper: configure and build the library's unit tests (vmpp_test_unit: core, map, residual) with
# AddressSanitizer + UndefinedBehaviorSanitizer in BIN (from the sources in SRC; with CLANG when
# given: it compiles these Eigen-heavy tests about twice as fast as g++), then run it; any
# sanitizer report fails the test. The 1e7-point soak and the [heavy] statistics (80 map builds of
# tilted floors, 1000-trial Monte Carlo fits per axis, the fusion modes over five 40k-point floors,
# 300-map Monte Carlo runs of the face margin and of keying by projection) are left to the normal
# build: they repeat code paths the other tests cover, and take minutes under ASan (the last two
# 181 s of a 220 s run). The randomised eviction sequences run here.
set(_tests vmpp_test_unit)
set(_compiler)
if(CLANG)
  set(_compiler -DCMAKE_CXX_COMPILER=${CLANG})
endif()
# Unity build: one translation unit per test executable instantiates the map templates once instead
# of once per file (when the tests were three executables: 304 instead of 404 CPU-seconds to build
# them; their three unity files compiled in 265 CPU-seconds, the one file of vmpp_test_unit in 147).
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SRC} -B ${BIN} ${_compiler} -DCMAKE_BUILD_TYPE= -DVMPP_SANITIZE=ON
                        -DVMPP_BUILD_BENCHMARKS=OFF -DVMPP_HEADER_CHECK=OFF -DVMPP_INSTALL=OFF -DCMAKE_UNITY_BUILD=ON
                RESULT_VARIABLE rc OUTPUT_QUIET)
if(rc)
  message(FATAL_ERROR "sanitizer build: configure failed (${rc})")
endif()
execute_process(COMMAND ${CMAKE_COMMAND} --build ${BIN} -j2 --target ${_tests} RESULT_VARIABLE rc OUTPUT_VARIABLE out
                ERROR_VARIABLE out)
if(rc)
  message(FATAL_ERROR "sanitizer build: build failed (${rc}):\n${out}")
endif()
set(ENV{ASAN_OPTIONS} "detect_leaks=1:abort_on_error=0:halt_on_error=1")
set(ENV{UBSAN_OPTIONS} "print_stacktrace=1:halt_on_error=1")
foreach(_t IN LISTS _tests)
  execute_process(COMMAND ${BIN}/tests/${_t} "~[soak]~[heavy]" RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err
                  WORKING_DIRECTORY ${BIN})
  string(REGEX MATCH "test cases:[^\n]*|All tests passed[^\n]*" _summary "${out}")
  message(STATUS "${_t} under ASan+UBSan: ${_summary}")
  if(rc OR err MATCHES "runtime error|AddressSanitizer|LeakSanitizer")
    message(FATAL_ERROR "${_t} failed under the sanitizers (exit ${rc}):\n${out}\n${err}")
  endif()
endforeach()
