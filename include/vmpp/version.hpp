// SPDX-License-Identifier: BSD-3-Clause
// vmpp — library version.
#pragma once

#define VMPP_VERSION_MAJOR 0
#define VMPP_VERSION_MINOR 1
#define VMPP_VERSION_PATCH 0

namespace vmpp {
/// "major.minor.patch" of these headers.
inline constexpr const char* kVersionString = "0.1.0";
}  // namespace vmpp
