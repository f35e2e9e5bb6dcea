# Simulator: scenes from analytic primitives, spinning and rosette LiDARs, IMU, ground truth.
find_package(CLI11 REQUIRED)
add_executable(vmpp_sim vmpp_sim.cpp)
target_include_directories(vmpp_sim PRIVATE ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(vmpp_sim PRIVATE vmpp::vmpp CLI11::CLI11 vmpp_project_warnings)
target_compile_definitions(vmpp_sim PRIVATE VMPP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
