find_package(benchmark REQUIRED)

function(vmpp_add_benchmark name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE vmpp::vmpp benchmark::benchmark vmpp_project_warnings)
endfunction()

vmpp_add_benchmark(vmpp_bench_plane bench_plane_accumulator.cpp)
vmpp_add_benchmark(vmpp_bench_voxel_map bench_voxel_map.cpp)

if(NOT CMAKE_BUILD_TYPE STREQUAL "Release" AND NOT CMAKE_CONFIGURATION_TYPES)
  message(STATUS "vmpp: benchmarks are configured without CMAKE_BUILD_TYPE=Release; figures will not be representative")
endif()
