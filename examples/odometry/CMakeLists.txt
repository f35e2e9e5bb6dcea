# Odometry applications (CLI11 from Debian's libcli11-dev).
find_package(CLI11 REQUIRED)
add_executable(vmpp_lo vmpp_lo.cpp)
target_include_directories(vmpp_lo PRIVATE ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(vmpp_lo PRIVATE vmpp::vmpp CLI11::CLI11 vmpp_project_warnings)
target_compile_definitions(vmpp_lo PRIVATE VMPP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")

add_executable(vmpp_lio vmpp_lio.cpp)
target_include_directories(vmpp_lio PRIVATE ${PROJECT_SOURCE_DIR}/examples)
target_compile_definitions(vmpp_lio PRIVATE VMPP_EXAMPLES_DIR="${PROJECT_SOURCE_DIR}/examples")
target_link_libraries(vmpp_lio PRIVATE vmpp::vmpp CLI11::CLI11 vmpp_project_warnings)
