find_package(Catch2 2 REQUIRED)
find_package(Threads REQUIRED)
include(Catch)

# Catch2's implementation is compiled once and shared by the two runners: test_main.cpp (the unit
# and example tests) and realdata/realdata_main.cpp (the tests on real recorded data, which skip
# when their dataset folder is absent).
add_library(vmpp_catch_impl OBJECT catch_impl.cpp)
target_include_directories(vmpp_catch_impl PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(vmpp_catch_impl PUBLIC Catch2::Catch2)
add_library(vmpp_test_main OBJECT test_main.cpp)
target_include_directories(vmpp_test_main PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
add_library(vmpp_realdata_main OBJECT realdata/realdata_main.cpp)
target_include_directories(vmpp_realdata_main PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
# Catch2's implementation is not what the tests measure: unoptimised it builds in 10 s instead of
# 24 s (GCC 12), and CI is bound by total compile time.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(catch_impl.cpp PROPERTIES COMPILE_OPTIONS -O0)
endif()

# Real recorded data lives beside the project (../shared/data); tests that need it skip without it.
set(VMPP_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Folder of the real datasets")

function(vmpp_add_test name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:vmpp_test_main> $<TARGET_OBJECTS:vmpp_catch_impl>)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE vmpp::vmpp Catch2::Catch2 Threads::Threads vmpp_project_warnings)
  target_compile_definitions(${name} PRIVATE VMPP_SHARED_DATA_DIR="${VMPP_SHARED_DATA_DIR}")
  if(VMPP_UNITY_TESTS)
    # One translation unit per executable, however many files (CMake's default batch is 8).
    set_target_properties(${name} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 0)
  endif()
  # A test case whose name ctest cannot pass back to Catch (a ';' splits it) would run nothing and
  # pass: make "No test cases matched" a failure.
  catch_discover_tests(${name} TEST_PREFIX "${name}: " PROPERTIES FAIL_REGULAR_EXPRESSION "No test cases matched")
endfunction()

# The library's unit tests (core, map, residual) in one executable: as one unity translation unit
# the Plane, PlaneAccumulator and VoxelMap templates they share are instantiated once instead of
# three times (GCC 12 -O3: 171 instead of 265 CPU-seconds; clang-14 with the sanitizers: 147
# instead of 265).
vmpp_add_test(vmpp_test_unit core/test_point_noise_model.cpp core/test_plane.cpp core/test_plane_accumulator.cpp
              core/test_so3.cpp map/test_voxel_key.cpp map/test_plane_forest.cpp map/test_voxel_hash_table.cpp
              map/test_voxel_map.cpp map/test_voxel_map_lifecycle.cpp residual/test_point_to_plane.cpp)
vmpp_add_test(vmpp_test_examples examples/test_ply_reader.cpp examples/test_pcd_reader.cpp examples/test_datasets.cpp
              examples/test_ieskf.cpp examples/test_voxel_grid.cpp examples/test_lidar_odometry.cpp
              examples/test_sweep_aligner.cpp examples/test_registration_skew.cpp examples/test_pose_prior.cpp
              examples/test_shared_plane_covariance.cpp examples/test_standstill_detector.cpp
              examples/test_ground_truth_trajectory.cpp examples/test_sweep_observability.cpp
              examples/test_worker_pool.cpp)
target_include_directories(vmpp_test_examples PRIVATE ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(vmpp_test_examples PRIVATE vmpp_odometry)
file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/scratch)
target_compile_definitions(vmpp_test_examples PRIVATE VMPP_TEST_SCRATCH_DIR="${CMAKE_CURRENT_BINARY_DIR}/scratch")

if(VMPP_HAVE_CERES)
  find_package(Ceres REQUIRED)  # imported targets are directory-scoped
  vmpp_add_test(vmpp_test_ceres examples/test_ceres_cost.cpp)
  target_include_directories(vmpp_test_ceres PRIVATE ${PROJECT_SOURCE_DIR}/examples)
  target_link_libraries(vmpp_test_ceres PRIVATE vmpp_explicit_instances Ceres::ceres)
  add_test(NAME example_ceres_registration COMMAND vmpp_ceres_registration)
endif()

# vmpp_lo on bad input: a message naming the file and the problem, and a non-zero exit.
set(_bad "${CMAKE_CURRENT_BINARY_DIR}/bad_kitti")
add_test(NAME vmpp_lo_bad_input_setup COMMAND ${CMAKE_COMMAND} -DDIR=${_bad} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/make_bad_kitti.cmake)
set_tests_properties(vmpp_lo_bad_input_setup PROPERTIES FIXTURES_SETUP bad_kitti)
foreach(_case "missing|${_bad}/no_such_folder|no_such_folder: no such folder"
              "truncated|${_bad}/truncated|000001.bin: truncated scan"
              "mismatch|${_bad}/mismatch|poses.txt: 1 poses for 2 scans"
              "stuck_times|${_bad}/stuck_times|times.txt: time 2 \\(0.500000 s\\) is not later than the one before"
              "bad_times|${_bad}/bad_times|times.txt: line 2 is not one number \\(a scan's time, s\\)")
  string(REPLACE "|" ";" _parts "${_case}")
  list(GET _parts 0 _name)
  list(GET _parts 1 _dir)
  list(GET _parts 2 _expect)
  add_test(NAME vmpp_lo_bad_input_${_name}
           COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>;--kitti;${_dir}" "-DEXPECT=${_expect}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
  set_tests_properties(vmpp_lo_bad_input_${_name} PROPERTIES FIXTURES_REQUIRED bad_kitti)
endforeach()

# vmpp_lo on the simulator, in memory (per-point times: each sweep's start and end poses solved with
# its points), its defaults (change detection 5 among them), the first 10 s of the forest with the
# spinning LiDAR: measured ATE 0.0036 m (0.0034 m with --deskew passes; 0.0038 m without change
# detection; 0.0037 m since the down-sampler's face merge); the bound is ATE < 0.01 m. Where vmpp_lo does not hold yet (the rosette): README.
# With the standstill test (--standstill auto, default; the scene stands still for 2 s, 19 sweeps
# after the first): ATE 0.0036 m, 23 static scans (the 24th has moved 1.7 cm). The bound is 19-24
# static scans: fewer if the test misses the standstill, more if it lets 4 cm of motion pass.
add_test(NAME vmpp_lo_sim_forest COMMAND vmpp_lo --scene forest --duration 10)
set_tests_properties(vmpp_lo_sim_forest PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 100, \"ate_rmse_m\": 0\\.00.*\"static_scans\": (19|2[0-4]), \"standstill\": \"auto\",")
# The corridor's first 5 s (3 m wide: the 2 m coarse level once pulled a right pose 0.9 m off at the
# first pillar, ATE 0.19 m), defaults: measured ATE 0.0043 m (0.0035 m and one scan unsure with
# --deskew passes), no scan unsure; the bound is ATE < 0.01 m, no scan unsure, and the summary
# reports the default change detection (5) that the map was given. With the standstill test
# (default): ATE 0.0058 m, 0.035° at the end and 0.120° at most, 25 static scans: along a corridor
# forward motion hardly changes the ranges, and the 24th and 25th scans, 1.7 and 2.9 cm on, pass as
# still (README, "Standstill at the start").
add_test(NAME vmpp_lo_sim_corridor COMMAND vmpp_lo --scene corridor --duration 5)
set_tests_properties(vmpp_lo_sim_corridor PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 50, \"ate_rmse_m\": 0\\.00[0-9]*,.*\"end_error_deg\": 0\\.0[0-9]*, \"max_rotation_error_deg\": 0\\.[01][0-9]*,.*\"unsure_scans\": 0,.*\"change_detection\": 5,")
# The corridor's first 20 s, through its first corner (scan 128: the turn rate steps from 0 to
# 86°/s): measured ATE 0.0057 m, no scan unsure (without the motion prior, --prior-acceleration 0
# --prior-angular-acceleration 0: 0.0059 m and two unsure, scans 129 and 135, whose alignments
# ended at the 30-iteration limit: 129, the sweep in which the rate steps, 1.5° off and still
# creeping; 135, 0.14° off, where one residual of 2379 entering and leaving drove a 2-cycle of
# 0.009° steps). The bound is ATE < 0.015 m, at most two scans unsure, and no pose implausible: the
# truth itself leaves constant velocity by 5.7° there, against the 29° that the motion test
# (LidarOdometrySettings::max_angular_acceleration_radps2) allows at 10 Hz. Measured again with the
# prior-held test: ATE 0.0056 m, one scan unsure, and no scan with a direction the motion prior
# holds (LidarOdometrySettings::unsure_points_over_prior_information), which the bound requires:
# the spinning LiDAR sees the side walls and the floor through the turn. With the down-sampler's
# face merge (--downsample-merge, default 0.06 m): ATE 0.0050 m, one scan unsure, none prior-held.
# Rotation against the truth from the first pose on: 0.091° at the end, 2.32° at most (scan 128, the
# sweep in which the rate steps); the bound is < 0.5° at the end and < 3° at any scan. The first 5 s
# (vmpp_lo_sim_corridor above): 0.015° at the end and 0.086° at most, bound < 0.1° and < 0.2°.
# With the standstill test (default): ATE 0.0056 m, two scans unsure, none implausible or
# prior-held, 0.059° at the end and 2.31° at most.
add_test(NAME vmpp_lo_sim_corridor_corner COMMAND vmpp_lo --scene corridor --duration 20)
set_tests_properties(vmpp_lo_sim_corridor_corner PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 200, \"ate_rmse_m\": 0\\.(00|01[0-4])[0-9]*,.*\"end_error_deg\": 0\\.[0-4][0-9]*, \"max_rotation_error_deg\": [0-2]\\.[0-9]*,.*\"unsure_scans\": [0-2],.*\"implausible_motion_scans\": 0, \"prior_held_scans\": 0,")
# The same 20 s with the yaw rate ramped into the corner over 0.5 s (--corner-transition 0.5, a
# clothoid of 0.75 m at either end of the corner) instead of stepping: measured ATE 0.0044 m, one
# scan unsure, and 0.31° at most against the truth (2.31° with the step, scan 128), 0.012° at the
# end. The bound: ATE < 0.01 m and < 1° at any scan, which the step's 2.3° fails.
add_test(NAME vmpp_lo_sim_corridor_corner_clothoid COMMAND vmpp_lo --scene corridor --duration 20 --corner-transition 0.5)
set_tests_properties(vmpp_lo_sim_corridor_corner_clothoid PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 200, \"ate_rmse_m\": 0\\.00[0-9]*,.*\"max_rotation_error_deg\": 0\\.[0-9]*,.*\"unsure_scans\": [0-2],.*\"implausible_motion_scans\": 0, \"prior_held_scans\": 0,")
# Localisation against a map of the ground truth (--map-at-reference: every scan aligned from the
# constant-velocity prediction of the true poses, then inserted at its true pose), so that each
# error is one scan's. The corridor's walls lie on faces of the 0.3 m down-sampling grid; without
# the down-sampler's face merge each scan rolls ±0.2° towards level (median 0.186°, p95 0.349°
# over the first 20 s), with it median 0.045°, p95 0.131° (measured). Bounds: median < 0.1°,
# p95 < 0.2°, and the face merge reported on. The same with the standstill test (default).
add_test(NAME vmpp_lo_sim_corridor_map_at_reference COMMAND vmpp_lo --scene corridor --duration 20 --map-at-reference)
set_tests_properties(vmpp_lo_sim_corridor_map_at_reference PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"downsample_merge_m\": 0\\.0600,.*\"map_at_reference\": true,.*\"scan_error_deg_median\": 0\\.0[0-9]*, \"scan_error_deg_p95\": 0\\.[01][0-9]*,")
# The rosette's first 10 s in the forest, its map started from the sweeps of the first second
# (--static-start 1; the scene stands still for 2 s): measured ATE 0.0110 m (0.0169 m without the
# motion prior); without a static start and before trace admission and the motion prior 0.128 m,
# where one sweep's map rolled the next 1.8°. The bound is ATE < 0.03 m, 9 static scans.
add_test(NAME vmpp_lo_sim_forest_rosette_static_start COMMAND vmpp_lo --scene forest --lidar rosette --duration 10 --static-start 1)
set_tests_properties(vmpp_lo_sim_forest_rosette_static_start PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 100, \"ate_rmse_m\": 0\\.0[0-2][0-9]*,.*\"static_scans\": 9,")
# The rosette's first 20 s on the street, no static start, defaults (trace admission on for the
# rosette: a voxel's points wait for a second trace of the pattern): measured ATE 0.022 m, end
# error 0.22 m (0.030 and 0.19 m without the motion prior); with --trace-admission off (and no
# motion prior) 0.72 m and 54 m, lost. The bound is ATE < 0.1 m with trace admission reported on.
# With the standstill test (default; the scene stands still for 2 s, 19 sweeps after the first):
# ATE 0.0175 m, end error 0.030 m, 22 static scans (the 23rd has moved 1.3 cm); with --standstill
# off 0.0205 m and 0.236 m. The bound is also 19-24 static scans: fewer if the test misses the standstill,
# more if it lets 4 cm of motion pass.
add_test(NAME vmpp_lo_sim_street_rosette COMMAND vmpp_lo --scene street --lidar rosette --duration 20)
set_tests_properties(vmpp_lo_sim_street_rosette PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 200, \"ate_rmse_m\": 0\\.0[0-9]*,.*\"trace_admission\": true,.*\"static_scans\": (19|2[0-4]), \"standstill\": \"auto\",")
# The rosette's first 20 s in the square corridor, through its first corner, defaults: measured
# ATE 0.115 m, end error 0.24 m: 1–2 cm until the corner, where the rosette faces the end wall
# with 100–130 points a sweep and the error grows to 0.24 m. Without the motion prior
# (--prior-acceleration 0 --prior-angular-acceleration 0) the first aligned sweep turns 97° about
# the optical axis (the view of a square corridor is nearly the same turned by 90°) and the run
# is lost: ATE 56 m (1.65 m before the prediction's step-before rule, LidarOdometry::lastMotion).
# The bound, ATE < 0.35 m with the prior reported, fails for that and for a corner error three
# times as large. (Measured again with the prior-held test, the code since the figures above: ATE
# 0.307 m.) At the corner the view ahead holds the end wall and strips of floor and side wall, and
# the motion prior holds the pose along the wall: scans 127–137 report a direction held by the
# prior (LidarOdometrySettings::unsure_points_over_prior_information), 11 of the 200, where the
# error grows from 2 cm to 0.9 m (1.1 m at scan 138). The bound, 8–14 such scans, fails if the
# corner goes unflagged or the flag spreads to the straights. With the standstill test (default,
# 26 static scans): ATE 0.152 m, 11 scans prior-held.
add_test(NAME vmpp_lo_sim_corridor_rosette COMMAND vmpp_lo --scene corridor --lidar rosette --duration 20)
set_tests_properties(vmpp_lo_sim_corridor_rosette PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 200, \"ate_rmse_m\": 0\\.([0-2]|3[0-4])[0-9]*,.*\"prior_held_scans\": ([89]|1[0-4]),.*\"prior_acceleration_mps2\": 4\\.0000,")
# The first 90 s of the `dynamic` scene (two corridor laps; panels close 0.2 m in front of the
# walls at 30 s; 900 of its 1263 scans, through the first lap's slips at the start's corner),
# defaults: measured ATE 0.130 m (a 0.21 m step in the sweep in which the panels slide, README),
# 8 scans unsure (300-303 among them: retried, their inlier fraction still low); without change
# detection (--change-detection 0) it is lost (the whole scene: README). The bound, ATE < 0.2 m,
# fails for a lost run and for a regression of half the measured error. The motion test flags 6
# poses implausible (0.2 m off constant velocity allowed at 10 Hz): the slide at scan 300 (0.23 m)
# and 302, a slip of 0.36 m at the start's corner and its return (530-532), and 544. Before the
# motion prior there were 13, the corner's slips then being 530-533 and 543-549 (0.2-2.8 m). The
# bound, 1-9, fails if the slide goes unflagged and if the slips of before, or flags on the good
# path, come back. Measured again at a2ef0c3 (the code since the figures above): ATE 0.130 m, 7
# scans unsure (129, 300-303, 524, 543), one pose implausible, the slide at scan 300 (0.23 m off
# the truth); at the corner no step leaves constant velocity by more than the test allows now
# (530-532 and 544 were flagged), the error there staying near the slide's 0.3 m. With the
# down-sampler's face merge (default since): ATE 0.1315 m, 9 scans unsure (129, 300-303, 543-545,
# 832), 4 poses implausible: the slide at 300, and 543-545 at the corner (0.19-0.33 m off).
# With the standstill test (default, 25 static scans): ATE 0.1309 m, 16 scans unsure, 4 poses
# implausible.
add_test(NAME vmpp_lo_sim_dynamic COMMAND vmpp_lo --scene dynamic --duration 90)
set_tests_properties(vmpp_lo_sim_dynamic PROPERTIES PASS_REGULAR_EXPRESSION
                     "\"scans\": 900, \"ate_rmse_m\": 0\\.(0|1)[0-9]*,.*\"implausible_motion_scans\": [1-9],.*\"change_detection\": 5,")
add_test(NAME vmpp_lo_static_start_needs_times COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>;--kitti;${_bad}/truncated;--static-start;1"
                                          "-DEXPECT=--static-start needs scan times" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
set_tests_properties(vmpp_lo_static_start_needs_times PROPERTIES FIXTURES_REQUIRED bad_kitti)
# --plot needs reference poses (checked before the run); on the simulator it writes the PNG and the
# two trajectories beside it.
add_test(NAME vmpp_lo_plot_needs_poses COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>;--kitti;${_bad}/no_poses;--plot;${_bad}/x.png"
                                          "-DEXPECT=--plot needs reference poses: give --poses, or put poses.txt in" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
set_tests_properties(vmpp_lo_plot_needs_poses PROPERTIES FIXTURES_REQUIRED bad_kitti)
add_test(NAME vmpp_lo_map_at_reference_needs_poses COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>;--kitti;${_bad}/no_poses;--map-at-reference"
                                          "-DEXPECT=--map-at-reference needs reference poses: give --poses, or put poses.txt in" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
set_tests_properties(vmpp_lo_map_at_reference_needs_poses PROPERTIES FIXTURES_REQUIRED bad_kitti)
set(_plot "${CMAKE_CURRENT_BINARY_DIR}/vmpp_lo_plot")
add_test(NAME vmpp_lo_plot COMMAND ${CMAKE_COMMAND} -DCMD=$<TARGET_FILE:vmpp_lo> -DDIR=${_plot}
                                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/check_lo_plot.cmake)
add_test(NAME vmpp_lo_needs_input COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>"
                                          "-DEXPECT=give --kitti DIR or --scene NAME" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
add_test(NAME vmpp_lo_kitti_or_scene COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>;--kitti;x;--scene;street"
                                          "-DEXPECT=excludes" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
# Numbers that are not finite are refused by name (CLI11's own checks let NaN through), and so is an
# empty range window.
foreach(_case "nan|--downsample;nan|--downsample: nan is not a finite number > 0"
              "inf|--prior-rotation;inf|--prior-rotation: inf is not a finite number > 0"
              "negative|--min-range;-1|--min-range: -1 is not a finite number >= 0"
              "range|--min-range;5;--max-range;1|--min-range \\(5 m\\) must be below --max-range \\(1 m\\)")
  string(REPLACE "|" ";" _parts "${_case}")
  list(GET _parts 0 _name)
  list(SUBLIST _parts 1 -1 _rest)
  list(POP_BACK _rest _expect)
  add_test(NAME vmpp_lo_bad_number_${_name}
           COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lo>;--scene;corridor;${_rest}" "-DEXPECT=${_expect}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
endforeach()

# The seed campaign script (examples/odometry/sim_campaign.py, Debian's /usr/bin/python3): a paired
# comparison of two spellings of the same settings, and the clear failures.
if(EXISTS /usr/bin/python3)
  set(_campaign_py ${PROJECT_SOURCE_DIR}/examples/odometry/sim_campaign.py)
  add_test(NAME sim_campaign_statistics COMMAND /usr/bin/python3 -m doctest ${_campaign_py})
  add_test(NAME sim_campaign_compare COMMAND ${CMAKE_COMMAND} -DPY=/usr/bin/python3 -DSCRIPT=${_campaign_py}
                                             -DAPP=$<TARGET_FILE:vmpp_lo> -DDIR=${CMAKE_CURRENT_BINARY_DIR}/sim_campaign
                                             -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/check_sim_campaign.cmake)
  add_test(NAME sim_campaign_failed_run COMMAND ${CMAKE_COMMAND}
           "-DCMD=/usr/bin/python3;${_campaign_py};--app;$<TARGET_FILE:vmpp_lo>;--scene;corridor;--seeds;1;--config;bad=--no-such-option;--out;${CMAKE_CURRENT_BINARY_DIR}/sim_campaign_bad"
           "-DEXPECT=failed: bad corridor spinning seed 1: exit [0-9]+, see .*corridor_spinning_s1.log"
           -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
  add_test(NAME sim_campaign_needs_app COMMAND ${CMAKE_COMMAND}
           "-DCMD=/usr/bin/python3;${_campaign_py};--app;${CMAKE_CURRENT_BINARY_DIR}/no_such_app;--scene;corridor;--seeds;1;--out;${CMAKE_CURRENT_BINARY_DIR}/sim_campaign_bad"
           "-DEXPECT=--app .*no_such_app: not an executable file" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
  add_test(NAME sim_campaign_bad_seeds COMMAND ${CMAKE_COMMAND}
           "-DCMD=/usr/bin/python3;${_campaign_py};--app;$<TARGET_FILE:vmpp_lo>;--scene;corridor;--seeds;8-1;--out;${CMAKE_CURRENT_BINARY_DIR}/sim_campaign_bad"
           "-DEXPECT=--seeds: '8-1' is not a seed or a range like 1-8" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
  # examples/odometry/window_motion.py: its extrapolations on a circular arc (doctest), and a clear
  # message for a trajectory without its reference.
  set(_window_py ${PROJECT_SOURCE_DIR}/examples/odometry/window_motion.py)
  add_test(NAME window_motion_extrapolation COMMAND /usr/bin/python3 -m doctest ${_window_py})
  add_test(NAME window_motion_unpaired COMMAND ${CMAKE_COMMAND}
           "-DCMD=/usr/bin/python3;${_window_py};--window;1:2;${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.txt"
           "-DEXPECT=files come in pairs: ESTIMATE.tum REFERENCE.tum" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
else()
  message(STATUS "vmpp: /usr/bin/python3 not found; the sim_campaign tests are not added")
endif()

# vmpp_sim writes a sequence that vmpp_lio --kitti reads back; broken copies give clear errors.
set(_sim "${CMAKE_CURRENT_BINARY_DIR}/sim_sequence")
add_test(NAME vmpp_sim_write COMMAND vmpp_sim --scene corridor --duration 8 --out ${_sim}/good)
set_tests_properties(vmpp_sim_write PROPERTIES FIXTURES_SETUP sim_sequence)
# The 8 s sequence read back: the rotation against the truth is 0.055° at most (bound < 0.3°).
add_test(NAME vmpp_lio_reads_sim_sequence COMMAND vmpp_lio --kitti ${_sim}/good --no-plot --out ${_sim}/est.tum
                                                   --ground-truth-out ${_sim}/gt.tum --map-out ${_sim}/map.csv)
set_tests_properties(vmpp_lio_reads_sim_sequence PROPERTIES FIXTURES_REQUIRED sim_sequence
                     PASS_REGULAR_EXPRESSION "\"scans\": 7[0-9], \"ate_rmse_m\": 0\\.0[0-4].*\"end_drift_pct\": 0\\.[0-4].*\"max_rotation_error_deg\": 0\\.[0-2]")
add_test(NAME vmpp_sim_bad_copies COMMAND ${CMAKE_COMMAND} -DSRC=${_sim}/good -DDST=${_sim}
                                          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/make_bad_sim.cmake)
set_tests_properties(vmpp_sim_bad_copies PROPERTIES FIXTURES_REQUIRED sim_sequence FIXTURES_SETUP bad_sim)
foreach(_case "imu|bad_imu|imu.csv: line 3 does not hold 7 numbers"
              "truncated|truncated|000003.bin: truncated scan"
              "times|times|times.txt: 79 scan times for 80 scans"
              "missing|no_such|no_such: no such folder"
              "imu_backwards|imu_backwards|imu.csv: line 3: time -1.000000 s is not after the previous sample's"
              "imu_repeated|imu_repeated|imu.csv: line 3: time 0.000000 s is not after the previous sample's"
              "imu_short|imu_short|imu.csv: the samples end at 0.005000 s, before the last scan does \\(8.000000 s\\)"
              "ground_truth_short|ground_truth_short|ground_truth.tum: the poses span 0.100000 to 0.100000 s, but the scans end from 0.100000 to 8.000000 s"
              "times_line|times_line|times.txt: line 1 is not two numbers \\(start and end of a scan, s\\)"
              "calibration|bad_calibration|calibration.txt: T_body_lidar's first three columns are not a rotation"
              "ground_truth|bad_ground_truth|ground_truth.tum: line 2 does not hold 8 numbers"
              "times_order|times_order|times.txt: line 2: a scan must not end before it starts, and must start after the scan before")
  string(REPLACE "|" ";" _parts "${_case}")
  list(GET _parts 0 _name)
  list(GET _parts 1 _dir)
  list(GET _parts 2 _expect)
  add_test(NAME vmpp_lio_bad_input_${_name}
           COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lio>;--kitti;${_sim}/${_dir};--no-plot" "-DEXPECT=${_expect}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)
  set_tests_properties(vmpp_lio_bad_input_${_name} PROPERTIES FIXTURES_REQUIRED bad_sim)
endforeach()
add_test(NAME vmpp_lio_bad_option COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_lio>;--scene;moon"
                                          "-DEXPECT=--scene: moon not in" -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)

# vmpp_sim --observability: the rosette corridor's first corner leaves scans 129-132 with a
# direction no sweep fixes (the position along the new leg; test_sweep_observability.cpp checks
# which), every earlier scan none; without --out or --observability it says what it needs.
add_test(NAME vmpp_sim_observability COMMAND vmpp_sim --scene corridor --lidar rosette --duration 14
                                             --observability ${_sim}/observability.csv)
set_tests_properties(vmpp_sim_observability PROPERTIES
                     PASS_REGULAR_EXPRESSION "observability.csv: 140 scans, 4 with a direction no sweep of returns fixes: 129-132\n")
if(EXISTS /usr/bin/python3)
  add_test(NAME vmpp_sim_observability_plot
           COMMAND ${CMAKE_COMMAND} -DSIM=$<TARGET_FILE:vmpp_sim> -DLO=$<TARGET_FILE:vmpp_lo>
                   -DSCRIPT=${PROJECT_SOURCE_DIR}/examples/sim/plot_observability.py
                   -DDIR=${CMAKE_CURRENT_BINARY_DIR}/observability_plot
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/check_observability_plot.cmake)
endif()
add_test(NAME vmpp_sim_needs_output COMMAND ${CMAKE_COMMAND} "-DCMD=$<TARGET_FILE:vmpp_sim>;--scene;corridor"
                                            "-DEXPECT=give --out DIR .the sequence., --observability FILE.csv, or both"
                                            -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/expect_failure.cmake)

# Tests on real recorded data: one ctest per dataset, skipped (exit 77) when the folder is absent.
add_executable(vmpp_test_realdata $<TARGET_OBJECTS:vmpp_realdata_main> $<TARGET_OBJECTS:vmpp_catch_impl> realdata/test_registration_pair.cpp
               realdata/test_imu_trajectory.cpp realdata/test_deskew_newer06.cpp realdata/test_kitti07_keyframes.cpp
               realdata/test_ouster_os1_128.cpp)
target_include_directories(vmpp_test_realdata PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/examples)
if(VMPP_UNITY_TESTS)
  set_target_properties(vmpp_test_realdata PROPERTIES UNITY_BUILD ON)
endif()
target_link_libraries(vmpp_test_realdata PRIVATE vmpp::vmpp vmpp_odometry Catch2::Catch2 Threads::Threads vmpp_project_warnings)
add_test(NAME realdata_registration_pair
         COMMAND vmpp_test_realdata ${VMPP_SHARED_DATA_DIR}/registration_pair "[registration]")
add_executable(vmpp_test_realdata_lo $<TARGET_OBJECTS:vmpp_realdata_main> $<TARGET_OBJECTS:vmpp_catch_impl> realdata/test_vmpp_lo_balm.cpp)
target_link_libraries(vmpp_test_realdata_lo PRIVATE Catch2::Catch2 vmpp_project_warnings)
target_compile_definitions(vmpp_test_realdata_lo PRIVATE VMPP_LO_EXE="$<TARGET_FILE:vmpp_lo>")
add_dependencies(vmpp_test_realdata_lo vmpp_lo)
add_test(NAME realdata_vmpp_lo_balm COMMAND vmpp_test_realdata_lo ${VMPP_SHARED_DATA_DIR}/balm_dev)
set_tests_properties(realdata_vmpp_lo_balm PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME realdata_imu_trajectory COMMAND vmpp_test_realdata ${VMPP_SHARED_DATA_DIR}/imu_trajectory "[imu]")
add_test(NAME realdata_deskew_newer06 COMMAND vmpp_test_realdata ${VMPP_SHARED_DATA_DIR}/deskew_newer06 "[deskew]")
add_test(NAME realdata_kitti07_keyframes COMMAND vmpp_test_realdata ${VMPP_SHARED_DATA_DIR}/kitti07_keyframes "[kitti07]")
add_test(NAME realdata_ouster_os1_128 COMMAND vmpp_test_realdata ${VMPP_SHARED_DATA_DIR}/ouster_os1_128 "[ouster]")
set_tests_properties(realdata_imu_trajectory realdata_deskew_newer06 realdata_kitti07_keyframes realdata_ouster_os1_128
                     PROPERTIES SKIP_RETURN_CODE 77)
# vmpp_lio on every simulated scene: one ctest per case so that -j2 spreads them.
add_executable(vmpp_test_lio_scenes sim/test_lio_scenes.cpp $<TARGET_OBJECTS:vmpp_test_main> $<TARGET_OBJECTS:vmpp_catch_impl>)
target_link_libraries(vmpp_test_lio_scenes PRIVATE Catch2::Catch2 vmpp_project_warnings)
target_compile_definitions(vmpp_test_lio_scenes PRIVATE VMPP_LIO_EXE="$<TARGET_FILE:vmpp_lio>")
add_dependencies(vmpp_test_lio_scenes vmpp_lio)
catch_discover_tests(vmpp_test_lio_scenes TEST_PREFIX "lio_scenes: " PROPERTIES FAIL_REGULAR_EXPRESSION "No test cases matched")
add_test(NAME realdata_runner_skips_without_data COMMAND vmpp_test_realdata ${CMAKE_CURRENT_BINARY_DIR}/no_such_dataset)
set_tests_properties(realdata_runner_skips_without_data PROPERTIES PASS_REGULAR_EXPRESSION "SKIPPED: dataset folder")
set_tests_properties(realdata_registration_pair PROPERTIES SKIP_RETURN_CODE 77)

# --- Packaging: the ways users consume vmpp -------------------------------------------------------
add_test(NAME readme_snippet COMMAND vmpp_readme_snippet)
add_test(NAME example_minimal COMMAND vmpp_minimal)

set(_consumer_src "${CMAKE_CURRENT_SOURCE_DIR}/consumer")
set(_consumer_bin "${CMAKE_CURRENT_BINARY_DIR}/consumer")
set(_prefix "${_consumer_bin}/install_prefix")
set(_build_type "$<IF:$<CONFIG:>,Release,$<CONFIG>>")

# 1. cmake --install into a scratch prefix, then find_package(vmpp) from it.
add_test(NAME consumer_install
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DPREFIX=${_prefix}
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/install_fresh.cmake)
set_tests_properties(consumer_install PROPERTIES FIXTURES_SETUP vmpp_installed)
add_test(NAME consumer_find_package
         COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${_consumer_src} ${_consumer_bin}/find_package
                 --build-generator ${CMAKE_GENERATOR} --build-noclean
                 --build-options -DVMPP_CONSUME=package -DCMAKE_PREFIX_PATH=${_prefix} -DCMAKE_BUILD_TYPE=Release
                                 -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
                 --test-command vmpp_consumer)
set_tests_properties(consumer_find_package PROPERTIES FIXTURES_REQUIRED vmpp_installed)

# 2. add_subdirectory(vmpp) and 3. FetchContent with SOURCE_DIR.
foreach(_mode subdirectory fetchcontent)
  add_test(NAME consumer_${_mode}
           COMMAND ${CMAKE_CTEST_COMMAND} --build-and-test ${_consumer_src} ${_consumer_bin}/${_mode}
                   --build-generator ${CMAKE_GENERATOR} --build-noclean
                   --build-options -DVMPP_CONSUME=${_mode} -DVMPP_SOURCE_DIR=${PROJECT_SOURCE_DIR}
                                   -DCMAKE_BUILD_TYPE=Release -DCMAKE_CXX_COMPILER=${CMAKE_CXX_COMPILER}
                   --test-command vmpp_consumer)
endforeach()

# 4. Copy include/vmpp into a scratch folder and compile the README's snippet (map, insert, residual)
#    with a plain compiler call.
get_target_property(_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
add_test(NAME copy_headers_compile
         COMMAND ${CMAKE_COMMAND} -DSRC_INCLUDE=${PROJECT_SOURCE_DIR}/include/vmpp -DSCRATCH=${_consumer_bin}/copied
                 -DCXX=${CMAKE_CXX_COMPILER} "-DEIGEN_INCLUDE=${_eigen_inc}"
                 -DSOURCE=${PROJECT_BINARY_DIR}/readme_snippet/readme_snippet.cpp
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/copy_headers_compile.cmake)

# Sanitizers and fuzzing, run from the normal build so that the README's test command (and .ci/run)
# covers them: an ASan+UBSan build of the unit tests, a ThreadSanitizer run of the odometries' worker
# pool, and libFuzzer over map operations for 60 s and over the dataset readers for 30 s.
if(NOT VMPP_SANITIZE)
  find_program(VMPP_CLANGXX NAMES clang++-14 clang++)
  set(_clang "")
  if(VMPP_CLANGXX)
    set(_clang ${VMPP_CLANGXX})
  endif()
  add_test(NAME sanitizers_asan_ubsan_unit_tests
           COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${CMAKE_BINARY_DIR}/sanitize "-DCLANG=${_clang}"
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/sanitizer_check.cmake)
  # The two longest tests start first so that -j2 overlaps them with the rest.
  set_tests_properties(sanitizers_asan_ubsan_unit_tests PROPERTIES TIMEOUT 1800 COST 10000)
  # The odometries' worker threads under ThreadSanitizer (about 2 s to build and run).
  set(_tsan_cxx ${CMAKE_CXX_COMPILER})
  if(VMPP_CLANGXX)
    set(_tsan_cxx ${VMPP_CLANGXX})
  endif()
  add_test(NAME sanitizers_tsan_worker_pool
           COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${CMAKE_BINARY_DIR}/tsan -DCXX=${_tsan_cxx}
                   -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/tsan_check.cmake)
  set_tests_properties(sanitizers_tsan_worker_pool PROPERTIES TIMEOUT 300)
  if(VMPP_CLANGXX)
    add_test(NAME fuzz_voxel_map_60s
             COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${CMAKE_BINARY_DIR}/fuzz -DCLANG=${VMPP_CLANGXX}
                     -DTARGET=vmpp_fuzz_voxel_map -DCORPUS=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus -DSECONDS=60
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/fuzz_check.cmake)
    set_tests_properties(fuzz_voxel_map_60s PROPERTIES TIMEOUT 900 COST 9000)
    # The dataset readers (PCD, PLY, LZF), in a build folder of their own so both can run at once.
    add_test(NAME fuzz_readers_30s
             COMMAND ${CMAKE_COMMAND} -DSRC=${PROJECT_SOURCE_DIR} -DBIN=${CMAKE_BINARY_DIR}/fuzz_readers
                     -DCLANG=${VMPP_CLANGXX} -DTARGET=vmpp_fuzz_readers
                     -DCORPUS=${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus_readers -DSECONDS=30
                     -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/fuzz_check.cmake)
    set_tests_properties(fuzz_readers_30s PROPERTIES TIMEOUT 600 COST 5000)
  else()
    foreach(_fuzz fuzz_voxel_map_60s fuzz_readers_30s)
      add_test(NAME ${_fuzz} COMMAND ${CMAKE_COMMAND} -E echo "clang++-14 not found (bash .ci/install-deps installs it)")
      set_tests_properties(${_fuzz} PROPERTIES WILL_FAIL TRUE)
    endforeach()
  endif()
endif()
