// SPDX-License-Identifier: BSD-3-Clause
// vmpp — umbrella header: everything the library offers, Eigen as the only dependency.
#pragma once

#include "vmpp/version.hpp"

#include "vmpp/core/types.hpp"
#include "vmpp/core/chi_square.hpp"
#include "vmpp/core/so3.hpp"
#include "vmpp/core/point_noise_model.hpp"
#include "vmpp/core/plane.hpp"
#include "vmpp/core/plane_accumulator.hpp"

#include "vmpp/map/voxel_key.hpp"
#include "vmpp/map/plane_forest.hpp"
#include "vmpp/map/voxel_hash_table.hpp"
#include "vmpp/map/point_cloud_traits.hpp"
#include "vmpp/map/voxel_map.hpp"
#include "vmpp/residual/point_to_plane.hpp"
