// The one entry point into Catch2's implementation (catch_impl.cpp): Catch's Session is declared
// only where the implementation is compiled.
#pragma once

namespace vmpp_test {
/// Catch::Session().run(argc, argv): runs the test cases the arguments select, returns the exit code.
int runCatch(int argc, char** argv);
}  // namespace vmpp_test
