find_package(benchmark REQUIRED)

# The map and matching benchmarks measure the plain header-only build, the one a program gets by
# default (not VMPP_EXTERN_TEMPLATES: with it GCC 12 compiles bench_match.cpp in 38 instead of 79 s,
# but it also inlines differently around the benchmarked calls).
function(vmpp_add_benchmark name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE vmpp::vmpp benchmark::benchmark vmpp_project_warnings)
endfunction()

vmpp_add_benchmark(vmpp_bench_plane bench_plane_accumulator.cpp)
vmpp_add_benchmark(vmpp_bench_voxel_map bench_voxel_map.cpp)

# Baseline for matching: nanoflann (Debian's libnanoflann-dev), the k-d tree FAST-LIO-style systems use.
find_package(nanoflann REQUIRED)
vmpp_add_benchmark(vmpp_bench_match bench_match.cpp)
target_link_libraries(vmpp_bench_match PRIVATE nanoflann::nanoflann)

# Continuous-time sweep alignment against the rigid one (the odometry example's vmpp_odometry
# library and the simulator's headers, from examples/: only when the examples or tests are built).
if(TARGET vmpp_odometry)
  vmpp_add_benchmark(vmpp_bench_sweep_align bench_sweep_align.cpp)
  target_link_libraries(vmpp_bench_sweep_align PRIVATE vmpp_odometry)
  # Trace admission and the motion prior, each against the same work without it.
  vmpp_add_benchmark(vmpp_bench_odometry_options bench_odometry_options.cpp)
  target_link_libraries(vmpp_bench_odometry_options PRIVATE vmpp_odometry)
else()
  message(STATUS "vmpp: examples and tests are off, so the sweep-alignment and odometry-option benchmarks are not built")
endif()

if(NOT CMAKE_BUILD_TYPE STREQUAL "Release" AND NOT CMAKE_CONFIGURATION_TYPES)
  message(STATUS "vmpp: benchmarks are configured without CMAKE_BUILD_TYPE=Release; figures will not be representative")
endif()

# Smoke runs under ctest: every benchmark runs once, at the smallest sizes where a full set would
# take minutes (the 10^6 and 10^7-point maps), so that a benchmark that crashes or throws fails the
# test suite instead of its next timing session. The figures of these runs mean nothing.
if(VMPP_BUILD_TESTS)
  add_test(NAME benchmark_smoke_plane COMMAND vmpp_bench_plane --benchmark_min_time=0.001)
  add_test(NAME benchmark_smoke_match COMMAND vmpp_bench_match --benchmark_min_time=0.001)
  add_test(NAME benchmark_smoke_sweep_align COMMAND vmpp_bench_sweep_align --benchmark_min_time=0.001)
  add_test(NAME benchmark_smoke_odometry_options COMMAND vmpp_bench_odometry_options --benchmark_min_time=0.001)
  # The face-margin and change-detection builds have no 10^4-point case; their 10^5 ones run. (Every
  # 10^5 case: 17 s of the suite's time, where these take 7 s.)
  add_test(NAME benchmark_smoke_voxel_map
           COMMAND vmpp_bench_voxel_map --benchmark_min_time=0.001
                   "--benchmark_filter=/10000/|BuildFaceMargin/100000/|BuildChangeDetection/100000/")
endif()
