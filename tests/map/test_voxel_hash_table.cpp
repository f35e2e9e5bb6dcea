// VoxelHashTable against std::unordered_map under randomised insert / erase / find sequences.
#include <catch2/catch.hpp>

#include <unordered_map>

#include <vmpp/map/voxel_hash_table.hpp>

#include "support/test_support.hpp"

using vmpp::VoxelHashTable;
using vmpp::VoxelKey;

TEST_CASE("voxel hash table matches std::unordered_map over 2e5 random operations", "[hash_table][property]") {
  auto rng = vmpp_test::makeRng(91);
  VoxelHashTable table;
  std::unordered_map<VoxelKey, std::uint32_t, vmpp::VoxelKeyHash> ref;
  std::uniform_int_distribution<int> coord(-40, 40), op(0, 9);
  std::string err;
  int erased = 0, inserted = 0;
  for (int i = 0; i < 200000 && err.empty(); ++i) {
    const VoxelKey k{coord(rng), coord(rng), coord(rng) / 8};  // dense keys: long probe runs
    const int o = op(rng);
    if (o < 5) {
      const auto value = static_cast<std::uint32_t>(i);
      const auto [v, ins] = table.insert(k, value);
      const auto r = ref.emplace(k, value);
      if (ins != r.second || v != r.first->second) err = "insert disagrees";
      inserted += ins;
    } else if (o < 8) {
      const bool e = table.erase(k);
      if (e != (ref.erase(k) == 1)) err = "erase disagrees";
      erased += e;
    } else {
      const auto it = ref.find(k);
      if (table.find(k) != (it == ref.end() ? VoxelHashTable::kEmpty : it->second)) err = "find disagrees";
    }
    if (table.size() != ref.size()) err = "size disagrees";
    if (err.empty() && i % 20000 == 0) {
      // Every entry findable, and nothing extra.
      std::size_t seen = 0;
      table.forEach([&](const VoxelKey& key, std::uint32_t v) {
        ++seen;
        const auto it = ref.find(key);
        if (it == ref.end() || it->second != v) err = "forEach yields a wrong entry";
      });
      for (const auto& [key, v] : ref)
        if (table.find(key) != v) err = "entry lost";
      if (seen != ref.size()) err = "forEach count differs";
    }
    if (!err.empty()) FAIL("operation " << i << ": " << err);
  }
  CHECK(inserted > 50000);
  CHECK(erased > 20000);
  CHECK(2 * table.size() <= table.capacity());
  CHECK(table.bytesHeld() == table.capacity() * 16);
}

TEST_CASE("voxel hash table basics", "[hash_table]") {
  VoxelHashTable t;
  CHECK(t.find(VoxelKey{1, 2, 3}) == VoxelHashTable::kEmpty);
  CHECK_FALSE(t.erase(VoxelKey{1, 2, 3}));
  CHECK(t.insert(VoxelKey{1, 2, 3}, 7).second);
  CHECK(t.insert(VoxelKey{1, 2, 3}, 8) == std::make_pair(std::uint32_t{7}, false));
  CHECK(t.find(VoxelKey{1, 2, 3}) == 7u);
  CHECK_THROWS_AS(t.insert(VoxelKey{0, 0, 0}, VoxelHashTable::kEmpty), std::invalid_argument);
  CHECK(t.erase(VoxelKey{1, 2, 3}));
  CHECK(t.empty());
}
