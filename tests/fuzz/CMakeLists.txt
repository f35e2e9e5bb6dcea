# libFuzzer targets over VoxelMap operations and the dataset readers (clang only: configure with CMAKE_CXX_COMPILER=clang++).
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "VMPP_FUZZ needs clang (libFuzzer); configure with -DCMAKE_CXX_COMPILER=clang++-14")
endif()
add_executable(vmpp_fuzz_voxel_map fuzz_voxel_map.cpp)
target_link_libraries(vmpp_fuzz_voxel_map PRIVATE vmpp::vmpp)
# Line tables are all a crash report needs (file:line in every frame); full -g debug info of the
# Eigen templates took clang-14 40 instead of 28 s to compile this file.
target_compile_options(vmpp_fuzz_voxel_map PRIVATE -O1 -gline-tables-only -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
target_link_options(vmpp_fuzz_voxel_map PRIVATE -fsanitize=fuzzer,address,undefined)

# The examples' dataset readers (header-only, under examples/).
add_executable(vmpp_fuzz_readers fuzz_readers.cpp)
target_include_directories(vmpp_fuzz_readers PRIVATE ${PROJECT_SOURCE_DIR}/examples)
target_link_libraries(vmpp_fuzz_readers PRIVATE vmpp::vmpp)
target_compile_options(vmpp_fuzz_readers PRIVATE -O1 -gline-tables-only -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all)
target_link_options(vmpp_fuzz_readers PRIVATE -fsanitize=fuzzer,address,undefined)
