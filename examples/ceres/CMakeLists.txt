# Optional: built only where Ceres Solver is found (Debian's libceres-dev).
find_package(Ceres QUIET)
if(NOT Ceres_FOUND)
  message(STATUS "vmpp: Ceres not found, the Ceres example and its test are skipped")
  return()
endif()
add_executable(vmpp_ceres_registration ceres_registration.cpp)
target_link_libraries(vmpp_ceres_registration PRIVATE vmpp_explicit_instances Ceres::ceres vmpp_project_warnings)
set(VMPP_HAVE_CERES ON PARENT_SCOPE)
