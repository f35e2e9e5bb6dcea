// Catch2's implementation, compiled once for both test runners (test_main.cpp and
// realdata/realdata_main.cpp), which only define main() and call runCatch.
#define CATCH_CONFIG_RUNNER
#include <catch2/catch.hpp>

#include "catch_runner.hpp"

int vmpp_test::runCatch(int argc, char** argv) { return Catch::Session().run(argc, argv); }
