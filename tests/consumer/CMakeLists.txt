# A tiny downstream project that uses vmpp the three supported ways.
cmake_minimum_required(VERSION 3.16)
project(vmpp_consumer LANGUAGES CXX)

set(VMPP_CONSUME "package" CACHE STRING "package | subdirectory | fetchcontent")
set(VMPP_SOURCE_DIR "" CACHE PATH "vmpp source tree (subdirectory, fetchcontent)")

if(VMPP_CONSUME STREQUAL "package")
  find_package(vmpp 0.1 REQUIRED)
elseif(VMPP_CONSUME STREQUAL "subdirectory")
  add_subdirectory("${VMPP_SOURCE_DIR}" vmpp)
elseif(VMPP_CONSUME STREQUAL "fetchcontent")
  include(FetchContent)
  FetchContent_Declare(vmpp SOURCE_DIR "${VMPP_SOURCE_DIR}")
  FetchContent_MakeAvailable(vmpp)
else()
  message(FATAL_ERROR "unknown VMPP_CONSUME=${VMPP_CONSUME}")
endif()

if(NOT TARGET vmpp::vmpp)
  message(FATAL_ERROR "vmpp::vmpp was not defined")
endif()
# As a subproject vmpp must not add its tests, examples or header checks.
foreach(t vmpp_header_check vmpp_explicit_instances vmpp_minimal vmpp_test_unit)
  if(TARGET ${t})
    message(FATAL_ERROR "vmpp added its own target ${t} as a subproject")
  endif()
endforeach()

add_executable(vmpp_consumer main.cpp)
target_link_libraries(vmpp_consumer PRIVATE vmpp::vmpp)
