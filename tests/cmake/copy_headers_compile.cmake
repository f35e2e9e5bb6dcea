# ctest helper: the "copy include/vmpp into your LIO" path. Copies the headers to a scratch folder and
# compiles SOURCE with a plain compiler call that knows only that folder and Eigen, then runs it.
file(REMOVE_RECURSE "${SCRATCH}")
file(MAKE_DIRECTORY "${SCRATCH}/include")
file(COPY "${SRC_INCLUDE}" DESTINATION "${SCRATCH}/include")
set(incs)
foreach(d IN LISTS EIGEN_INCLUDE)
  list(APPEND incs "-I${d}")
endforeach()
execute_process(COMMAND "${CXX}" -std=c++17 -O2 -I "${SCRATCH}/include" ${incs} "${SOURCE}" -o "${SCRATCH}/prog"
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "compiling ${SOURCE} against the copied headers failed (${rc})")
endif()
execute_process(COMMAND "${SCRATCH}/prog" RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "the program built from the copied headers failed (${rc})")
endif()
