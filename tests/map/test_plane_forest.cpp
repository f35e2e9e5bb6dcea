// PlaneForest: randomised operation sequences against a naive disjoint-set; depth ≤ 2 after every
// operation, kid counts right, member lists complete.
#include <algorithm>
#include <catch2/catch.hpp>

#include <map>
#include <numeric>
#include <string>
#include <vector>

#include <vmpp/map/plane_forest.hpp>

#include "support/test_support.hpp"

using vmpp::PlaneForest;

namespace {

/// The obviously correct reference: parent array with path halving, no balancing.
struct NaiveDisjointSet {
  std::vector<std::uint32_t> parent;
  std::uint32_t make() {
    parent.push_back(static_cast<std::uint32_t>(parent.size()));
    return parent.back();
  }
  std::uint32_t find(std::uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) { parent[find(a)] = find(b); }
};

/// Checks one tree: every member's parent is the root (depth ≤ 2), the root is a root, the member
/// list has kidCount + 1 distinct nodes. Returns an empty string or what is wrong.
std::string treeError(const PlaneForest& f, PlaneForest::NodeId root, std::vector<char>& mark) {
  if (!f.isRoot(root)) return "winner is not a root";
  std::size_t count = 0;
  std::string err;
  f.forEachMember(root, [&](PlaneForest::NodeId n) {
    if (f.root(n) != root) err = "member not pointing at its root";
    if (mark[n]) err = "member listed twice";
    mark[n] = 1;
    ++count;
  });
  f.forEachMember(root, [&](PlaneForest::NodeId n) { mark[n] = 0; });
  if (count != f.kidCount(root) + 1u) err = "member list size != kid count + 1";
  return err;
}

/// Full check: the same partition as the naive set (a bijection between roots), depth ≤ 2
/// everywhere, kid counts equal to the class sizes minus one.
std::string forestError(const PlaneForest& f, NaiveDisjointSet& naive) {
  if (f.size() != naive.parent.size()) return "sizes differ";
  std::map<std::uint32_t, std::uint32_t> naive_to_forest, forest_to_naive, class_size;
  for (std::uint32_t x = 0; x < f.size(); ++x) {
    const auto rn = naive.find(x);
    const auto rf = f.root(x);
    if (!f.isRoot(rf)) return "depth > 2";
    if (naive_to_forest.emplace(rn, rf).first->second != rf) return "partition differs (split class)";
    if (forest_to_naive.emplace(rf, rn).first->second != rn) return "partition differs (merged classes)";
    ++class_size[rf];
  }
  for (const auto& [root, n] : class_size)
    if (f.kidCount(root) + 1u != n) return "kid count wrong";
  return {};
}

}  // namespace

TEST_CASE("plane forest matches a naive disjoint-set over 1e5 random operations", "[forest][property]") {
  auto rng = vmpp_test::makeRng(61);
  PlaneForest forest;
  NaiveDisjointSet naive;
  std::uniform_real_distribution<double> op(0.0, 1.0);
  int unions = 0, makes = 0, max_kids = 0, full_checks = 0;
  std::vector<char> mark;
  std::string err;
  constexpr int kOps = 100000;
  for (int i = 0; i < kOps; ++i) {
    const double r = op(rng);
    if (forest.size() < 2 || r < 0.35) {
      if (forest.makeNode() != naive.make()) err = "node ids differ";
      mark.push_back(0);
      ++makes;
    } else {
      // Mostly local unions (like neighbouring voxels), some far apart.
      const auto n = static_cast<std::uint32_t>(forest.size());
      std::uniform_int_distribution<std::uint32_t> pick(0, n - 1);
      const std::uint32_t a = pick(rng);
      const std::uint32_t b = r < 0.8 ? std::min(n - 1, a + 1 + pick(rng) % 16) : pick(rng);
      const auto kids_a = forest.kidCount(forest.root(a)), kids_b = forest.kidCount(forest.root(b));
      const bool joined = forest.root(a) == forest.root(b);
      const auto expected_winner = kids_b > kids_a ? forest.root(b) : forest.root(a);
      // The nodes whose root this union changes: the other tree's, reported once each by unite.
      std::vector<std::uint32_t> expected_moved, moved;
      if (!joined) {
        const auto loser = expected_winner == forest.root(a) ? forest.root(b) : forest.root(a);
        forest.forEachMember(loser, [&](std::uint32_t m) { expected_moved.push_back(m); });
      }
      const auto winner = forest.unite(a, b, [&](std::uint32_t m) {
        if (forest.root(m) != expected_winner) err = "a reported node is not yet re-pointed";
        moved.push_back(m);
      });
      std::sort(expected_moved.begin(), expected_moved.end());
      std::sort(moved.begin(), moved.end());
      if (moved != expected_moved) err = "unite reported other nodes than those it re-pointed";
      naive.unite(a, b);
      ++unions;
      if (!joined && forest.kidCount(winner) != kids_a + kids_b + 1u) err = "kid counts do not add up";
      if (winner != expected_winner) err = "the root with fewer kids survived";
      if (err.empty()) err = treeError(forest, winner, mark);  // the only tree this operation changed
      max_kids = std::max<int>(max_kids, static_cast<int>(forest.kidCount(winner)));
    }
    if (err.empty() && (i % 2000 == 0 || i == kOps - 1)) {
      err = forestError(forest, naive);
      ++full_checks;
    }
    if (!err.empty()) {
      FAIL("operation " << i << ": " << err);
    }
  }
  CHECK(full_checks == 51);
  INFO("nodes " << makes << ", unions " << unions << ", largest tree " << max_kids + 1);
  CHECK(makes > 30000);
  CHECK(max_kids > 1000);  // the sequence did build large trees
}

TEST_CASE("plane forest basics", "[forest]") {
  PlaneForest f;
  const auto a = f.makeNode(), b = f.makeNode(), c = f.makeNode();
  CHECK(f.isRoot(a));
  CHECK(f.unite(a, a) == a);
  CHECK(f.unite(a, b) == a);  // tie: a's root wins
  CHECK(f.kidCount(a) == 1u);
  CHECK(f.unite(c, b) == a);  // c has fewer kids: absorbed
  CHECK(f.root(c) == a);
  CHECK(f.kidCount(a) == 2u);
  CHECK(f.unite(b, c) == a);  // already joined
  std::vector<PlaneForest::NodeId> members;
  f.forEachMember(a, [&](PlaneForest::NodeId n) { members.push_back(n); });
  CHECK(members == std::vector<PlaneForest::NodeId>{a, b, c});
  CHECK(f.bytesHeld() >= 3 * 16u);
}

TEST_CASE("plane forest with detach matches a relabelling reference over 2e4 random operations", "[forest][property]") {
  // Reference: a class label per node; unite relabels, detach gives the node a fresh label.
  auto rng = vmpp_test::makeRng(77);
  PlaneForest f;
  std::vector<std::uint32_t> label;
  std::uint32_t next_label = 0;
  std::vector<char> mark;
  for (int op = 0; op < 20000; ++op) {
    const double u = vmpp_test::uniform(rng, 0, 1);
    if (f.size() < 2 || u < 0.1) {
      f.makeNode();
      label.push_back(next_label++);
      mark.push_back(0);
      continue;
    }
    const auto a = static_cast<PlaneForest::NodeId>(vmpp_test::uniform(rng, 0, double(f.size())));
    const auto b = static_cast<PlaneForest::NodeId>(vmpp_test::uniform(rng, 0, double(f.size())));
    if (u < 0.7) {
      f.unite(a, b);
      const std::uint32_t la = label[a], lb = label[b];
      for (auto& l : label)
        if (l == lb) l = la;
    } else {
      const bool was_root = f.isRoot(a);
      const auto old_root = f.root(a);
      const auto rest = f.detach(a);
      label[a] = next_label++;
      REQUIRE(f.isRoot(a));
      REQUIRE(f.kidCount(a) == 0);
      if (rest != PlaneForest::kInvalid) {
        REQUIRE(treeError(f, rest, mark).empty());
        if (!was_root) REQUIRE(rest == old_root);
      }
    }
    if (op % 500 == 0 || op == 19999) {
      // Same partition, depth ≤ 2, kid counts = class sizes − 1.
      std::map<std::uint32_t, std::uint32_t> l2r, r2l, size;
      for (std::uint32_t x = 0; x < f.size(); ++x) {
        const auto r = f.root(x);
        REQUIRE(f.isRoot(r));
        REQUIRE(l2r.emplace(label[x], r).first->second == r);
        REQUIRE(r2l.emplace(r, label[x]).first->second == label[x]);
        ++size[r];
      }
      for (const auto& [r, n] : size) {
        REQUIRE(f.kidCount(r) + 1u == n);
        REQUIRE(treeError(f, r, mark).empty());
      }
    }
  }
}
