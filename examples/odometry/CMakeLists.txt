# Odometry applications (CLI11 from Debian's libcli11-dev).
find_package(CLI11 REQUIRED)
add_executable(vmpp_lo vmpp_lo.cpp)
target_include_directories(vmpp_lo PRIVATE ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(vmpp_lo PRIVATE vmpp::vmpp CLI11::CLI11 vmpp_project_warnings)
