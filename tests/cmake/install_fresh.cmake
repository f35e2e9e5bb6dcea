# ctest helper: install the vmpp build tree into an empty scratch prefix.
file(REMOVE_RECURSE "${PREFIX}")
execute_process(COMMAND "${CMAKE_COMMAND}" --install "${BUILD_DIR}" --prefix "${PREFIX}" RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "cmake --install failed (${rc})")
endif()
foreach(f include/vmpp/vmpp.hpp include/vmpp/explicit_instantiation.hpp share/cmake/vmpp/vmppConfig.cmake
          share/cmake/vmpp/vmppConfigVersion.cmake share/cmake/vmpp/vmppTargets.cmake)
  if(NOT EXISTS "${PREFIX}/${f}")
    message(FATAL_ERROR "installed tree lacks ${f}")
  endif()
endforeach()
