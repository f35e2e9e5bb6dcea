// Runner of the tests on real recorded data (../shared/data). When a dataset folder is missing the
// runner prints what it looked for and exits 77, which ctest reports as skipped.
#include "catch_runner.hpp"  // Catch2, compiled in ../catch_impl.cpp

#include <cstdio>
#include <string>
#include <sys/stat.h>

int main(int argc, char** argv) {
  // argv[1]: the dataset folder this run needs; the remaining arguments go to Catch.
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s DATASET_DIR [catch options]\n", argv[0]);
    return 2;
  }
  struct stat st {};
  if (stat(argv[1], &st) != 0 || !S_ISDIR(st.st_mode)) {
    std::printf("SKIPPED: dataset folder %s not found (real recorded data lives in ../shared/data)\n", argv[1]);
    return 77;
  }
  setenv("VMPP_DATASET_DIR", argv[1], 1);
  argv[1] = argv[0];
  return vmpp_test::runCatch(argc - 1, argv + 1);
}
