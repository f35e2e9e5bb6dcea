// Runner of the unit and example tests (Catch2's implementation: catch_impl.cpp).
#include "catch_runner.hpp"

int main(int argc, char** argv) { return vmpp_test::runCatch(argc, argv); }
