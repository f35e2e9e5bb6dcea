# The odometry front ends' compiled parts, built once and linked by the applications, the tests and
# the sweep-alignment benchmark: LidarOdometry's registration and map update, LidarInertialOdometry's
# scan update, the sweep alignment and the rigid alignment of the odometry's cloud type. Each of
# those instantiates the same Eigen solvers and matcher templates (GCC 12, one file alone: about
# 24 s for alignToMap, 29 s more for alignSweepToMap and 14 s for LidarOdometry itself), which every
# file that used them compiled again. The map's insert path comes from vmpp_explicit_instances.
find_package(Threads REQUIRED)
add_library(vmpp_odometry STATIC lidar_odometry.cpp lidar_inertial_odometry.cpp sweep_aligner.cpp
                                 gauss_newton_aligner.cpp)
target_include_directories(vmpp_odometry PUBLIC ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(vmpp_odometry PUBLIC vmpp_explicit_instances Threads::Threads PRIVATE vmpp_project_warnings)

# Odometry applications (CLI11 from Debian's libcli11-dev).
find_package(CLI11 REQUIRED)
add_executable(vmpp_lo vmpp_lo.cpp)
target_link_libraries(vmpp_lo PRIVATE vmpp_odometry CLI11::CLI11 vmpp_project_warnings)
target_compile_definitions(vmpp_lo PRIVATE VMPP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

add_executable(vmpp_lio vmpp_lio.cpp)
target_compile_definitions(vmpp_lio PRIVATE VMPP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
target_link_libraries(vmpp_lio PRIVATE vmpp_odometry CLI11::CLI11 vmpp_project_warnings)
