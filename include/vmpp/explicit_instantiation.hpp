// SPDX-License-Identifier: BSD-3-Clause
// vmpp — the map's templates compiled once per program instead of once per file.
//
// vmpp is header-only: every file that inserts into a VoxelMap<float> or VoxelMap<double> compiles
// the whole insert path (plane fits, merging, change detection): 15-19 s of GCC 12 at -O3 in each
// of vmpp's example files that insert doubles. A program with many such files can compile it once:
//
//   1. define VMPP_EXTERN_TEMPLATES for every file of the program (CMake:
//      target_compile_definitions(app PRIVATE VMPP_EXTERN_TEMPLATES)); vmpp/map/voxel_map.hpp then
//      declares VoxelMap<float> and VoxelMap<double> `extern template`;
//   2. include this header in exactly one .cpp file of the program, which defines them.
//
// The code is the same: only the out-of-line entry points of the insert path (VoxelMap::insertOne
// and VoxelMap::finishInsert) stop being compiled in the other files, which call them; queries and
// matching stay inline everywhere (a smaller file may make the compiler inline differently around
// them). Without VMPP_EXTERN_TEMPLATES this header only adds one more copy of those members, which
// the linker folds. Other scalar types are instantiated implicitly as usual.
#pragma once

#include "vmpp/vmpp.hpp"

namespace vmpp {
template class VoxelMap<float>;
template class VoxelMap<double>;
}  // namespace vmpp
