// SPDX-License-Identifier: BSD-3-Clause
// vmpp — the plane forest of VoxelMap++ (Algorithm 1, DESIGN §5): union-find over voxel nodes in
// which every node points straight at its root at all times (depth ≤ 2).
#pragma once

#include <cstdint>
#include <limits>
#include <stdexcept>
#include <vector>

#include "vmpp/core/types.hpp"

namespace vmpp {

/// Disjoint sets of voxel nodes. A root is a father plane; every other member ("kid") stores its
/// root directly. When two trees join, the root with fewer kids is absorbed and every node of the
/// absorbed tree is re-pointed to the winner — the paper's max-kids rule with pruning, i.e. union by
/// size with full re-pointing. Total re-pointing work is O(n log n) over any sequence of unions.
///
/// root() is O(1) and never mutates, so concurrent queries are safe while nobody calls makeNode or
/// unite. Node ids are dense indices from 0.
class PlaneForest {
 public:
  using NodeId = std::uint32_t;
  static constexpr NodeId kInvalid = std::numeric_limits<NodeId>::max();

  /// A new singleton tree; returns its id. Throws std::length_error past 2³² − 2 nodes.
  NodeId makeNode() {
    if (nodes_.size() >= static_cast<std::size_t>(kInvalid))
      throw std::length_error("vmpp::PlaneForest: node id space exhausted");
    const NodeId id = static_cast<NodeId>(nodes_.size());
    nodes_.push_back(Node{id, kInvalid, id, 0});
    return id;
  }

  std::size_t size() const noexcept { return nodes_.size(); }
  bool contains(NodeId id) const noexcept { return id < nodes_.size(); }

  /// Root (father) of `id`: one array read. Precondition: contains(id).
  NodeId root(NodeId id) const noexcept { return nodes_[id].parent; }
  bool isRoot(NodeId id) const noexcept { return nodes_[id].parent == id; }
  /// Number of non-root members of the tree rooted at `root_id` (precondition: isRoot(root_id)).
  std::uint32_t kidCount(NodeId root_id) const noexcept { return nodes_[root_id].kids; }

  /// Joins the trees of a and b; returns the root of the joined tree (the root with more kids wins;
  /// on a tie, the root of a). Returns the common root when they are already joined.
  NodeId unite(NodeId a, NodeId b) {
    return unite(a, b, [](NodeId) {});
  }

  /// unite(a, b) that calls moved(node) for every node whose root changed (the absorbed tree, its
  /// old root first), after that node was re-pointed: for state cached per node by the caller.
  template <typename F>
  NodeId unite(NodeId a, NodeId b, F&& moved) {
    NodeId ra = root(a), rb = root(b);
    if (ra == rb) return ra;
    if (nodes_[rb].kids > nodes_[ra].kids) std::swap(ra, rb);
    // Re-point every node of rb's tree (rb first, then its list) to ra, then splice the lists.
    for (NodeId n = rb; n != kInvalid; n = nodes_[n].next) {
      nodes_[n].parent = ra;
      moved(n);
    }
    nodes_[nodes_[ra].tail].next = rb;
    nodes_[ra].tail = nodes_[rb].tail;
    nodes_[ra].kids += nodes_[rb].kids + 1;
    nodes_[rb].kids = 0;
    nodes_[rb].tail = rb;  // meaningless for a non-root; kept self-consistent
    return ra;
  }

  /// Takes `id` out of its tree; the other members stay together. When `id` was the root, its first
  /// member becomes the root and every member is re-pointed to it (depth stays ≤ 2). Returns the root
  /// of the remaining tree, or kInvalid when `id` was alone. O(tree size).
  NodeId detach(NodeId id) {
    const NodeId r = root(id);
    if (r == id) {
      const NodeId heir = nodes_[id].next;
      if (heir == kInvalid) return kInvalid;
      for (NodeId n = heir; n != kInvalid; n = nodes_[n].next) nodes_[n].parent = heir;
      nodes_[heir].tail = nodes_[id].tail;
      nodes_[heir].kids = nodes_[id].kids - 1;
      nodes_[id] = Node{id, kInvalid, id, 0};
      return heir;
    }
    NodeId prev = r;
    while (nodes_[prev].next != id) prev = nodes_[prev].next;
    nodes_[prev].next = nodes_[id].next;
    if (nodes_[r].tail == id) nodes_[r].tail = prev;
    --nodes_[r].kids;
    nodes_[id] = Node{id, kInvalid, id, 0};
    return r;
  }

  /// Calls f(node) for every member of the tree rooted at root_id, the root first.
  template <typename F>
  void forEachMember(NodeId root_id, F&& f) const {
    for (NodeId n = root_id; n != kInvalid; n = nodes_[n].next) f(n);
  }

  /// Bytes held by the forest's containers (capacity, not just size).
  std::size_t bytesHeld() const noexcept { return nodes_.capacity() * sizeof(Node); }

  /// The bytes reserve(n) holds: what bytesHeld() reports after it, for a forest not larger before.
  static std::size_t bytesToReserve(std::size_t n) noexcept { return n * sizeof(Node); }

  void clear() { nodes_.clear(); }
  void reserve(std::size_t n) { nodes_.reserve(n); }

 private:
  struct Node {
    NodeId parent;  // the root; == own id for a root
    NodeId next;    // next member in the root's intrusive member list
    NodeId tail;    // for a root: last node of its member list
    std::uint32_t kids;  // for a root: number of non-root members
  };
  std::vector<Node> nodes_;
};

}  // namespace vmpp
