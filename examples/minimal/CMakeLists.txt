add_executable(vmpp_minimal minimal.cpp)
target_link_libraries(vmpp_minimal PRIVATE vmpp::vmpp vmpp_project_warnings)
