// Where the example tests write their files: a folder of the build tree (VMPP_TEST_SCRATCH_DIR).
#pragma once

#include <string>

namespace vmpp_test {

/// Path of `name` in the scratch folder.
inline std::string scratch(const std::string& name) { return std::string(VMPP_TEST_SCRATCH_DIR) + "/" + name; }

}  // namespace vmpp_test
