cmake_minimum_required(VERSION 3.16)
project(vmpp VERSION 0.1.0 DESCRIPTION "Mergeable voxel plane map (VoxelMap++) for LiDAR odometry" LANGUAGES CXX)

# Tests, benchmarks, examples and install rules default to ON only when vmpp is the top-level project,
# so that add_subdirectory / FetchContent consumers get the bare INTERFACE target.
if(CMAKE_SOURCE_DIR STREQUAL PROJECT_SOURCE_DIR)
  set(VMPP_IS_TOP_LEVEL ON)
else()
  set(VMPP_IS_TOP_LEVEL OFF)
endif()

option(VMPP_BUILD_TESTS "Build the vmpp unit tests" ${VMPP_IS_TOP_LEVEL})
option(VMPP_BUILD_BENCHMARKS "Build the vmpp benchmarks (Google Benchmark)" ${VMPP_IS_TOP_LEVEL})
option(VMPP_BUILD_EXAMPLES "Build the vmpp examples" ${VMPP_IS_TOP_LEVEL})
option(VMPP_INSTALL "Generate vmpp's install rules" ${VMPP_IS_TOP_LEVEL})
option(VMPP_SANITIZE "Build everything with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(VMPP_FUZZ "Build the libFuzzer target only (needs clang)" OFF)
option(VMPP_HEADER_CHECK "Compile every public header on its own (warnings are errors)" ${VMPP_IS_TOP_LEVEL})
option(VMPP_UNITY_TESTS "Compile each test executable as one translation unit: the map templates are instantiated once per executable, not once per file (faster full builds; OFF rebuilds only the edited test file)" ON)

if(NOT TARGET Eigen3::Eigen)
  find_package(Eigen3 3.3 REQUIRED NO_MODULE)
endif()

include(GNUInstallDirs)  # before $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>

add_library(vmpp INTERFACE)
add_library(vmpp::vmpp ALIAS vmpp)
target_include_directories(vmpp INTERFACE $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
                                          $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(vmpp INTERFACE cxx_std_17)
target_link_libraries(vmpp INTERFACE Eigen3::Eigen)

# Strict warnings for the project's own targets only (never put on the exported interface).
add_library(vmpp_project_warnings INTERFACE)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(vmpp_project_warnings INTERFACE -Wall -Wextra -Wpedantic -Wconversion -Wshadow)
endif()

file(GLOB_RECURSE VMPP_PUBLIC_HEADERS CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/include/vmpp/*.hpp")

if(VMPP_HEADER_CHECK)
  # One translation unit per public header, each including only that header.
  # vmpp/explicit_instantiation.hpp is the exception: its check is tests/header_check/instantiate.cpp,
  # which includes it first (a second file of its own would compile both map instances again).
  set(_vmpp_header_check_sources)
  set(_vmpp_checked_headers ${VMPP_PUBLIC_HEADERS})
  list(FILTER _vmpp_checked_headers EXCLUDE REGEX "/explicit_instantiation\\.hpp$")
  foreach(_hdr IN LISTS _vmpp_checked_headers)
    file(RELATIVE_PATH _rel "${PROJECT_SOURCE_DIR}/include" "${_hdr}")
    string(REPLACE "/" "__" _stem "${_rel}")
    set(_tu "${PROJECT_BINARY_DIR}/header_check/${_stem}.cpp")
    set(_content "#include <${_rel}>\n#include <${_rel}>  // include guard / pragma once\n")
    if(EXISTS "${_tu}")
      file(READ "${_tu}" _old)
    else()
      set(_old "")
    endif()
    if(NOT _old STREQUAL _content)
      file(WRITE "${_tu}" "${_content}")
    endif()
    list(APPEND _vmpp_header_check_sources "${_tu}")
  endforeach()
  add_library(vmpp_header_check OBJECT ${_vmpp_header_check_sources})
  target_link_libraries(vmpp_header_check PRIVATE vmpp::vmpp vmpp_project_warnings)
  if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(vmpp_header_check PRIVATE -Werror)
  endif()
endif()

if(VMPP_SANITIZE)
  add_compile_options(-O1 -gline-tables-only -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

if(VMPP_FUZZ)
  add_subdirectory(tests/fuzz)
  return()
endif()

if(VMPP_HEADER_CHECK OR VMPP_BUILD_EXAMPLES OR VMPP_BUILD_TESTS OR VMPP_BUILD_BENCHMARKS)
  # Every class template of the library instantiated explicitly for float and double (the header
  # check's instantiation file). Linking it defines VMPP_EXTERN_TEMPLATES, so the odometry library
  # and applications, the Ceres example, the sweep benchmark and the example, Ceres and real-data
  # tests compile VoxelMap's insert path here once instead of in each of their files
  # (vmpp/explicit_instantiation.hpp). The library's own unit tests, the map and matching
  # benchmarks, the minimal example, the README snippet and the consumer tests use the plain
  # header-only form.
  add_library(vmpp_explicit_instances STATIC tests/header_check/instantiate.cpp)
  target_link_libraries(vmpp_explicit_instances PUBLIC vmpp::vmpp PRIVATE vmpp_project_warnings)
  target_compile_definitions(vmpp_explicit_instances PUBLIC VMPP_EXTERN_TEMPLATES)
  if(VMPP_HEADER_CHECK AND CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
    target_compile_options(vmpp_explicit_instances PRIVATE -Werror)
  endif()
endif()

if(VMPP_BUILD_EXAMPLES OR VMPP_BUILD_TESTS)
  add_subdirectory(examples)
endif()

if(VMPP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

if(VMPP_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()

if(VMPP_INSTALL)
  include(CMakePackageConfigHelpers)
  set(VMPP_CMAKE_DIR "${CMAKE_INSTALL_DATADIR}/cmake/vmpp")  # header-only: architecture independent
  install(DIRECTORY include/vmpp DESTINATION "${CMAKE_INSTALL_INCLUDEDIR}" FILES_MATCHING PATTERN "*.hpp")
  install(TARGETS vmpp EXPORT vmppTargets)
  install(EXPORT vmppTargets NAMESPACE vmpp:: DESTINATION "${VMPP_CMAKE_DIR}")
  configure_package_config_file(cmake/vmppConfig.cmake.in "${PROJECT_BINARY_DIR}/vmppConfig.cmake"
                                INSTALL_DESTINATION "${VMPP_CMAKE_DIR}")
  write_basic_package_version_file("${PROJECT_BINARY_DIR}/vmppConfigVersion.cmake"
                                   COMPATIBILITY SameMinorVersion ARCH_INDEPENDENT)
  install(FILES "${PROJECT_BINARY_DIR}/vmppConfig.cmake" "${PROJECT_BINARY_DIR}/vmppConfigVersion.cmake"
          DESTINATION "${VMPP_CMAKE_DIR}")
  install(FILES LICENSE README.md DESTINATION "${CMAKE_INSTALL_DOCDIR}")
endif()
