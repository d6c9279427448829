// Collision checks of robot configurations in C++: forward kinematics, a box broad phase (per
// robot body a tree of the fixed environment's boxes, built once: a state visits the few
// pairs whose boxes meet, not the hundreds of a cluttered cell) and coal's narrow phase,
// with no Python call per state or per pair; the segment certificate
// of robots/certify.py (the same bounds, the same bisection) on coal's distances; and
// robots.motion's default planner, RRT-Connect with its shortcuts, on those checks.
//
// robots/statecheck.py builds a Checker from a CollisionWorld (the same joints, bodies,
// placements and pairs, pairs likeliest-to-hit first) and uses it for states, straight
// motions and certificates, voxel fields included (each moving body against the voxels:
// the grid's summed-volume table, then a mesh's triangles against the voxels they cover, or
// a primitive against the voxels' boundary surface); python-fcl stays the library of contact
// names and clearances.

#include <coal/BVH/BVH_model.h>
#include <coal/collision.h>
#include <coal/distance.h>
#include <coal/shape/convex.h>
#include <coal/shape/geometric_shapes.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace py = pybind11;
using Mat3 = Eigen::Matrix3d;
using Vec3 = Eigen::Vector3d;
template <typename T>
using Array = py::array_t<T, py::array::c_style | py::array::forcecast>;

namespace {

// Box tests get this much slack so that the narrow phase, not round-off, decides contacts.
constexpr double kPad = 1e-6;
// Points inside a body looked up in the voxels before anything else (its largest spheres').
constexpr size_t kWitnesses = 4;
// Vertices of a mesh body looked up in the voxels before its triangles are walked.
constexpr size_t kSurfacePoints = 32;
// Voxel clearance cells (Checker::cell_entry): bodies moved by at most this many joint
// coordinates get them (the UR5's links up to the second wrist, which five move), each cell
// this far (m) from its centre in body motion, at most kCellLimit cells a (body, voxel
// field), after which states are tested one by one.
constexpr size_t kCellCoords = 5;
// Cells of at most this many coordinates get their verdict at their first query, the
// narrower cells of more at their second (Cells::lazy).
constexpr size_t kEagerCoords = 3;
constexpr double kCellMotion = 4e-3;
constexpr size_t kCellLimit = 1 << 18;
// Triangle numbers a checker keeps in its cells' lists of triangles (Cell::list), all cells
// together; cells met after that walk the triangle tree.
constexpr size_t kListLimit = 1 << 22;
// Voxel tests that found the latest colliding states, kept to try before the next state is
// posed (Checker::recent_hits).
constexpr size_t kRecent = 8;

// The ray p + t·d (t > 0) against a triangle (Möller–Trumbore): 0 if it misses, else +1
// where it leaves through the triangle's front (d along the normal), -1 where it enters.
int ray_winding(const Vec3& p, const Vec3& d, const Vec3& a, const Vec3& b, const Vec3& c) {
  Vec3 e1 = b - a, e2 = c - a, h = d.cross(e2);
  double det = e1.dot(h);  // = -d·(e1 × e2)
  if (std::abs(det) < 1e-15) return 0;
  Vec3 s = p - a;
  double u = s.dot(h) / det;
  if (u < 0 || u > 1) return 0;
  Vec3 q = s.cross(e1);
  double w = d.dot(q) / det;
  if (w < 0 || u + w > 1 || e2.dot(q) / det <= 0) return 0;
  return det < 0 ? 1 : -1;
}

// The index of the voxel at ``f`` voxels from a grid's origin along an axis of ``n``, clamped
// to the grid: the floor of f clamped to [0, n - 1], by a cast of f clamped first (a cast is
// the floor of a positive number; std::floor is a dozen instructions without SSE4.1).
inline int cell_index(double f, int n) {
  return static_cast<int>(std::clamp(f, 0.0, static_cast<double>(n - 1)));
}

// r·x + t written out: Eigen makes the product of a 3×3 and a vector a call at -O2, and
// the voxel tests pose thousands of points a state.
inline Vec3 posed(const Mat3& r, const Vec3& t, const Vec3& x) {
  return Vec3(t[0] + r(0, 0) * x[0] + r(0, 1) * x[1] + r(0, 2) * x[2],
              t[1] + r(1, 0) * x[0] + r(1, 1) * x[1] + r(1, 2) * x[2],
              t[2] + r(2, 0) * x[0] + r(2, 1) * x[1] + r(2, 2) * x[2]);
}

// A node of a bounding-box tree (TriangleTree, BoxTree): its box, and its children or, for a
// leaf, its items' range in the tree's item order.
struct TreeNode {
  Vec3 lo, hi;
  int left = -1, right = -1;  // children; -1 for a leaf
  int first = 0, count = 0;   // a leaf's items: items[first, first + count)
};

// Builds the node of items [first, first + count) of ``items`` into ``nodes`` and returns its
// index: its box the union of ``bounds(item, lo, hi)`` grown by ``grow``, leaves of at most
// ``leaf`` items, else a median split on the widest spread of ``key(item)`` (a centre).
template <typename T, typename Bounds, typename Key>
int median_split(std::vector<T>& items, std::vector<TreeNode>& nodes, int first, int count,
                 int leaf, double grow, const Bounds& bounds, const Key& key) {
  int index = static_cast<int>(nodes.size());
  nodes.emplace_back();
  Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  Vec3 clo = lo, chi = hi;
  for (int i = first; i < first + count; ++i) {
    bounds(items[i], lo, hi);
    Vec3 c = key(items[i]);
    clo = clo.cwiseMin(c);
    chi = chi.cwiseMax(c);
  }
  nodes[index].lo = lo - Vec3::Constant(grow);
  nodes[index].hi = hi + Vec3::Constant(grow);
  if (count <= leaf) {
    nodes[index].first = first;
    nodes[index].count = count;
    return index;
  }
  int axis;
  (chi - clo).maxCoeff(&axis);
  auto begin = items.begin() + first, middle = begin + count / 2;
  std::nth_element(begin, middle, begin + count,
                   [&](const T& a, const T& b) { return key(a)[axis] < key(b)[axis]; });
  int left = median_split(items, nodes, first, count / 2, leaf, grow, bounds, key);
  int right =
      median_split(items, nodes, first + count / 2, count - count / 2, leaf, grow, bounds, key);
  nodes[index].left = left;
  nodes[index].right = right;
  return index;
}

// A triangle mesh with a bounding-box tree over its triangles (its own frame): which
// triangles a box or a ray can meet without testing them all. Leaves hold at most kLeaf
// triangles; a node's box is its triangles' bounds grown by kGrow, so that round-off in a
// test never drops a triangle the brute-force loop would have found.
struct TriangleTree {
  static constexpr int kLeaf = 4;
  static constexpr double kGrow = 1e-9;
  using Node = TreeNode;
  std::vector<Vec3> vertices;
  std::vector<std::array<int, 3>> triangles;  // in leaf order
  std::vector<Node> nodes;                    // nodes[0] the root (none for no triangles)

  TriangleTree() = default;
  TriangleTree(std::vector<Vec3> v, std::vector<std::array<int, 3>> t)
      : vertices(std::move(v)), triangles(std::move(t)) {
    if (triangles.empty()) return;
    auto bounds = [&](const std::array<int, 3>& tri, Vec3& lo, Vec3& hi) {
      for (int k : tri) {
        lo = lo.cwiseMin(vertices[k]);
        hi = hi.cwiseMax(vertices[k]);
      }
    };
    auto centroid = [&](const std::array<int, 3>& tri) { return this->centroid(tri); };
    median_split(triangles, nodes, 0, static_cast<int>(triangles.size()), kLeaf, kGrow, bounds,
                 centroid);
  }

  bool empty() const { return triangles.empty(); }

  Vec3 centroid(const std::array<int, 3>& t) const {
    return (vertices[t[0]] + vertices[t[1]] + vertices[t[2]]) / 3;
  }

  // Calls ``leaf(first, count)`` for every leaf whose box ``keep(lo, hi)`` accepts, its
  // ancestors' boxes accepted too; stops at the first leaf call that returns true.
  template <typename Keep, typename Leaf>
  bool any_leaf(Keep keep, Leaf leaf) const {
    if (nodes.empty()) return false;
    int stack[64], top = 0;
    stack[top++] = 0;
    while (top) {
      const Node& n = nodes[stack[--top]];
      if (!keep(n.lo, n.hi)) continue;
      if (n.left < 0) {
        if (leaf(n.first, n.count)) return true;
      } else {
        stack[top++] = n.left;
        stack[top++] = n.right;
      }
    }
    return false;
  }

  // The winding number of the ray p + t·d (t > 0) through the mesh: `ray_winding` summed
  // over the triangles whose leaf box the ray meets (a slab test).
  int winding(const Vec3& p, const Vec3& d) const {
    Vec3 inv = d.cwiseInverse();
    int total = 0;
    any_leaf(
        [&](const Vec3& lo, const Vec3& hi) {
          double t0 = 0, t1 = std::numeric_limits<double>::infinity();
          for (int i = 0; i < 3; ++i) {
            double a = (lo[i] - p[i]) * inv[i], b = (hi[i] - p[i]) * inv[i];
            t0 = std::max(t0, std::min(a, b));
            t1 = std::min(t1, std::max(a, b));
          }
          return t0 <= t1;
        },
        [&](int first, int count) {
          for (int i = first; i < first + count; ++i) {
            const auto& t = triangles[i];
            total += ray_winding(p, d, vertices[t[0]], vertices[t[1]], vertices[t[2]]);
          }
          return false;
        });
    return total;
  }

  // Whether a point lies inside the closed mesh: a winding number other than 0 along most
  // of three fixed rays (not the parity of crossings: a point inside two overlapping shells
  // of one mesh crosses an even number of faces).
  bool inside(const Vec3& p) const {
    static const Vec3 rays[3] = {Vec3(0.4395, 0.6176, 0.6522).normalized(),
                                 Vec3(-0.5774, 0.2113, 0.7887).normalized(),
                                 Vec3(0.1, -0.7, 0.707).normalized()};
    if (nodes.empty() || (p.array() < nodes[0].lo.array()).any() ||
        (p.array() > nodes[0].hi.array()).any())
      return false;  // outside the mesh's bounds
    int votes = 0;
    for (const Vec3& d : rays) votes += winding(p, d) != 0;
    return votes >= 2;
  }
};

// Spheres whose union holds a body (its frame), in a tree of bounding spheres: a node's
// sphere holds its children's, so a node clear of an obstacle clears all its leaves.
struct SphereTree {
  struct Node {
    Vec3 centre;
    double radius;
    int left = -1, right = -1;  // children; -1 for a leaf
  };
  std::vector<Node> nodes;  // nodes[0] the root (none for no spheres); leaves are the spheres

  SphereTree() = default;
  explicit SphereTree(std::vector<Node> spheres) {
    if (!spheres.empty()) split(spheres, 0, static_cast<int>(spheres.size()));
  }

  bool empty() const { return nodes.empty(); }

  // The node of spheres [first, first + count), split at the median along the widest spread
  // of their centres; returns its index.
  int split(std::vector<Node>& spheres, int first, int count) {
    if (count == 1) {
      nodes.push_back(spheres[first]);
      return static_cast<int>(nodes.size()) - 1;
    }
    Vec3 lo = Vec3::Constant(std::numeric_limits<double>::infinity()), hi = -lo, mean = Vec3::Zero();
    for (int i = first; i < first + count; ++i) {
      lo = lo.cwiseMin(spheres[i].centre);
      hi = hi.cwiseMax(spheres[i].centre);
      mean += spheres[i].centre / count;
    }
    Node node{mean, 0.0};
    for (int i = first; i < first + count; ++i)
      node.radius = std::max(node.radius, (spheres[i].centre - mean).norm() + spheres[i].radius);
    node.radius = node.radius * (1 + 1e-12) + 1e-12;
    int axis;
    (hi - lo).maxCoeff(&axis);
    auto begin = spheres.begin() + first, middle = begin + count / 2;
    std::nth_element(begin, middle, begin + count,
                     [&](const Node& a, const Node& b) { return a.centre[axis] < b.centre[axis]; });
    int index = static_cast<int>(nodes.size());
    nodes.push_back(node);
    int left = split(spheres, first, count / 2);
    int right = split(spheres, first + count / 2, count - count / 2);
    nodes[index].left = left;
    nodes[index].right = right;
    return index;
  }

  // Whether every leaf is ``apart(world centre, radius, leaf)``, posed by (rot, pos): a node
  // for which ``apart`` holds (as a ball) is not opened.
  template <typename Apart>
  bool all_apart(const Mat3& rot, const Vec3& pos, Apart apart) const {
    if (nodes.empty()) return false;
    int stack[64], top = 0;
    stack[top++] = 0;
    while (top) {
      const Node& n = nodes[stack[--top]];
      Vec3 c = pos + rot * n.centre;
      bool leaf = n.left < 0;
      if (apart(c, n.radius, leaf)) continue;
      if (leaf) return false;
      stack[top++] = n.left;
      stack[top++] = n.right;
    }
    return true;
  }
};

// Fixed world-aligned boxes (the environment's, which never move) in a tree, each leaf an
// item (a pair index): which items' boxes a query box comes within ``pad`` of, without
// testing them all. A node's box is the exact union of its items' (no growth: a node that
// a query box clears by the pad, each of its items' boxes clears too, in floating point).
struct BoxTree {
  static constexpr int kLeaf = 2;
  using Node = TreeNode;
  struct Item {
    Vec3 lo, hi;
    int id;
  };
  std::vector<Item> items;  // in leaf order
  std::vector<Node> nodes;  // nodes[0] the root (none for no items)

  BoxTree() = default;
  // Split at the median of the box centres along their widest spread.
  explicit BoxTree(std::vector<Item> all) : items(std::move(all)) {
    if (items.empty()) return;
    auto bounds = [](const Item& it, Vec3& lo, Vec3& hi) {
      lo = lo.cwiseMin(it.lo);
      hi = hi.cwiseMax(it.hi);
    };
    auto centre = [](const Item& it) -> Vec3 { return it.lo + it.hi; };  // twice the centre
    median_split(items, nodes, 0, static_cast<int>(items.size()), kLeaf, 0.0, bounds, centre);
  }

  // Appends to ``out`` the ids of the items whose box is not farther than ``pad`` from the
  // box [lo, hi] along some axis (the test of Checker::apart's world-aligned boxes).
  void near(const Vec3& lo, const Vec3& hi, double pad, std::vector<int>& out) const {
    if (nodes.empty()) return;
    int stack[64], top = 0;
    stack[top++] = 0;
    while (top) {
      const Node& n = nodes[stack[--top]];
      if ((lo.array() - n.hi.array() > pad).any() || (n.lo.array() - hi.array() > pad).any())
        continue;
      if (n.left >= 0) {
        stack[top++] = n.left;
        stack[top++] = n.right;
        continue;
      }
      for (int i = n.first; i < n.first + n.count; ++i) {
        const Item& it = items[i];
        if (!((lo.array() - it.hi.array() > pad).any() || (it.lo.array() - hi.array() > pad).any()))
          out.push_back(it.id);
      }
    }
  }
};

struct Joint {
  int parent, idx_q;
  bool revolute;
  Mat3 rot;  // placement in the parent joint's frame
  Vec3 trans, axis;
  // rot·K and rot·K² for K the cross-product matrix of the (unit) axis, for ``turned``.
  Mat3 turn_sin, turn_cos;

  // The placement of a revolute joint turned by v: rot·(I + sin v·K + (1 - cos v)·K²)
  // (Rodrigues) without a product of rotations.
  Mat3 turned(double v) const {
    return rot + std::sin(v) * turn_sin + (1 - std::cos(v)) * turn_cos;
  }
};

struct Body {
  int joint;  // -1: fixed in the world
  Mat3 rot;   // placement in the joint's frame (or the world)
  Vec3 trans, center, half;  // center, half: the body's local box
  std::shared_ptr<coal::CollisionGeometry> geometry;
  // Its convex hull (the shape itself for primitives): a cheaper distance that bounds the
  // real one from below, equal to it when ``hull_exact``.
  std::shared_ptr<coal::CollisionGeometry> hull;
  bool hull_exact;
  Vec3 anchor;  // a point of the body (local frame): inside voxels if the body is wholly inside
  // A mesh's triangles (local frame), for the test against voxels; none for a primitive.
  TriangleTree tree;
  std::string kind;  // box, sphere, cylinder, capsule or mesh
  std::vector<double> params;
  // Spheres whose union holds the whole solid body (local frame; robots.spheres), none if
  // it has none, also as a tree; the centres of the largest that lie inside the body.
  std::vector<Vec3> sphere_centres, witnesses;
  std::vector<double> sphere_radii;
  SphereTree spheres;
  std::vector<Vec3> surface_points;  // some of a mesh's vertices, spread over it
  double radius = 0;                 // half.norm(): the ball about its box
};

// Per voxel of a grid, a lower bound on the distance from any point of it to obstacle voxels
// in eighths of the pitch (rounded down, at most 255, 5.1 m at 2 cm voxels): the state
// check's "is this ball clear of them?" from a table a quarter the size of the float bounds
// (the certificate's), which stays in cache. A point outside the grid takes its nearest
// voxel's bound (its distance to anything in the grid is no less than its projection's).
struct Eighths {
  int nx = 0, ny = 0, nz = 0;
  Vec3 origin = Vec3::Zero();
  double size = 0, inv = 0, eighth = 0;
  std::vector<uint8_t> steps;

  Eighths() = default;
  Eighths(int x, int y, int z, const Vec3& o, double pitch, const std::vector<float>& bounds)
      : nx(x), ny(y), nz(z), origin(o), size(pitch), inv(1 / pitch), eighth(pitch / 8) {
    steps.resize(bounds.size());
    for (size_t i = 0; i < bounds.size(); ++i) {
      double q = std::min(std::floor(bounds[i] / eighth), 255.0);
      while (q > 0 && q * eighth > bounds[i]) --q;  // never above the float bound
      steps[i] = static_cast<uint8_t>(q);
    }
  }

  bool same_grid(const Eighths& o) const {
    return nx == o.nx && ny == o.ny && nz == o.nz && origin == o.origin && size == o.size;
  }

  // Where both are bounds of the same grid: the smaller, a bound to both fields' voxels.
  void merge(const Eighths& o) {
    for (size_t i = 0; i < steps.size(); ++i) steps[i] = std::min(steps[i], o.steps[i]);
  }

  // Whether the ball of centre ``c`` and radius ``r`` is farther than ``pad`` from every
  // obstacle voxel, by the bounds.
  bool ball_clear(const Vec3& c, double r, double pad) const {
    int i[3], n[3] = {nx, ny, nz};
    for (int k = 0; k < 3; ++k) i[k] = cell_index((c[k] - origin[k]) * inv, n[k]);
    return steps[(static_cast<size_t>(i[0]) * ny + i[1]) * nz + i[2]] * eighth > r + pad;
  }
};

std::vector<int32_t> summed(const std::vector<char>& mask, int nx, int ny, int nz);

// Obstacle voxels of one kind (robots.voxels.VoxelField): the grid for "any voxel in this box?"
// from a summed-volume table, the closed surface bounding the voxels for the narrow phase. A
// body whose surface meets no voxel is clear of them, wholly inside them (one of its points,
// its anchor, in a voxel), or holds some of them wholly inside it: a connected set of voxels
// is inside it when one voxel of the set (the set's anchor) has its centre inside it.
struct Voxels {
  int nx, ny, nz;
  Vec3 origin;
  double size, inv;  // inv: 1 / size (a product is cheaper than a division)
  std::vector<char> mask, anchors;        // nx * ny * nz, x slowest
  // The mask as bits, a z column in ``words`` 64-bit words per (x, y): the voxels a
  // triangle's box covers by a word a column, each obstacle voxel found by its bit.
  int words = 0;
  std::vector<uint64_t> bits;
  std::vector<size_t> anchor_list;        // the anchors' indices, ascending
  std::vector<int32_t> sums, anchor_sums;  // (nx + 1) * (ny + 1) * (nz + 1)
  std::shared_ptr<coal::CollisionGeometry> surface;
  double clear = 0;  // a body's box with no voxel within this is this far from the field
  // Per voxel, a lower bound on the distance from any point of it to the obstacle voxels
  // (robots.statecheck.voxel_distances); a point outside the grid takes its nearest voxel's.
  std::vector<float> distances;
  Eighths near;  // the same bounds, compact

  double bound(const Vec3& p) const {
    int i[3], n[3] = {nx, ny, nz};
    for (int k = 0; k < 3; ++k) i[k] = cell_index((p[k] - origin[k]) * inv, n[k]);
    return distances[at(i[0], i[1], i[2])];
  }

  size_t at(int x, int y, int z) const { return (static_cast<size_t>(x) * ny + y) * nz + z; }

  Vec3 centre(int x, int y, int z) const {
    return origin + (Vec3(x, y, z) + Vec3::Constant(0.5)) * size;
  }

  // The voxel index range [a, b) a world box [lo, hi] overlaps; false when empty.
  bool range(const Vec3& lo, const Vec3& hi, int a[3], int b[3]) const {
    int n[3] = {nx, ny, nz};
    for (int i = 0; i < 3; ++i) {  // clamped before the cast, which then is the floor
      a[i] = static_cast<int>(std::clamp((lo[i] - origin[i]) * inv, 0.0, double(n[i])));
      b[i] = static_cast<int>(std::clamp((hi[i] - origin[i]) * inv + 1, 0.0, double(n[i])));
      if (b[i] <= a[i]) return false;
    }
    return true;
  }

  static int64_t sum(const std::vector<int32_t>& s, int ny, int nz, int x, int y, int z) {
    return s[(static_cast<size_t>(x) * (ny + 1) + y) * (nz + 1) + z];
  }

  // Whether the world box [lo, hi] overlaps a voxel set in ``table``'s summed volumes.
  bool any_in(const std::vector<int32_t>& table, const Vec3& lo, const Vec3& hi) const {
    int a[3], b[3];
    if (!range(lo, hi, a, b)) return false;
    auto s = [&](int x, int y, int z) { return sum(table, ny, nz, x, y, z); };
    int64_t total = s(b[0], b[1], b[2]) - s(a[0], b[1], b[2]) - s(b[0], a[1], b[2]) -
                    s(b[0], b[1], a[2]) + s(a[0], a[1], b[2]) + s(a[0], b[1], a[2]) +
                    s(b[0], a[1], a[2]) - s(a[0], a[1], a[2]);
    return total > 0;
  }

  bool any_within(const Vec3& lo, const Vec3& hi) const { return any_in(sums, lo, hi); }

  // Calls ``test(x, y, z)`` for the obstacle voxels of the index range [a, b) in x, y, z
  // order until one returns true; whether one did.
  template <typename Test>
  bool any_voxel(const int a[3], const int b[3], Test test) const {
    int w0 = a[2] >> 6, w1 = (b[2] - 1) >> 6;
    for (int x = a[0]; x < b[0]; ++x)
      for (int y = a[1]; y < b[1]; ++y) {
        const uint64_t* column = &bits[(static_cast<size_t>(x) * ny + y) * words];
        for (int w = w0; w <= w1; ++w) {
          int from = std::max(a[2] - 64 * w, 0), to = std::min(b[2] - 64 * w, 64);
          uint64_t word = column[w] & (to == 64 ? ~uint64_t{0} : (uint64_t{1} << to) - 1) &
                          ~((uint64_t{1} << from) - 1);
          for (; word; word &= word - 1)
            if (test(x, y, 64 * w + __builtin_ctzll(word))) return true;
        }
      }
    return false;
  }

  // This grid's voxels and those of ``o`` (on the same grid) as one set: a body meets it
  // where it meets either, and holds a connected set of it wholly inside where it holds one
  // of either's (each union component wholly inside is made of components wholly inside).
  // The state check's (Checker::checks_); no surface or distance bounds of its own.
  void unite(const Voxels& o) {
    for (size_t i = 0; i < mask.size(); ++i) {
      mask[i] = mask[i] || o.mask[i];
      anchors[i] = anchors[i] || o.anchors[i];
    }
    for (size_t i = 0; i < bits.size(); ++i) bits[i] |= o.bits[i];
    anchor_list.insert(anchor_list.end(), o.anchor_list.begin(), o.anchor_list.end());
    std::sort(anchor_list.begin(), anchor_list.end());
    anchor_list.erase(std::unique(anchor_list.begin(), anchor_list.end()), anchor_list.end());
    sums = summed(mask, nx, ny, nz);
    anchor_sums = summed(anchors, nx, ny, nz);
    near.merge(o.near);
  }

  bool contains(const Vec3& p) const {
    int i[3], n[3] = {nx, ny, nz};
    for (int k = 0; k < 3; ++k) {
      double f = (p[k] - origin[k]) * inv;
      if (!(f >= 0 && f < n[k])) return false;
      i[k] = static_cast<int>(f);  // the floor, f being positive
    }
    return mask[(static_cast<size_t>(i[0]) * ny + i[1]) * nz + i[2]];
  }
};

// One configuration as the certificate sees it: the robot bodies' poses and boxes (the
// environment's are fixed: the checker's), per pair a distance lower bound (taken lazily:
// a pair's box gap only once a segment asks for it, then refined) and per body and
// coordinate how far the body reaches from that joint.
struct State {
  std::vector<Mat3> rot;
  std::vector<Vec3> pos, lo, hi;
  std::vector<double> lower, spans;    // lower: < 0 for a pair whose box gap is not taken yet
  std::vector<char> refined, sphered;  // per pair: bound by coal (kHull, kExact), by the spheres
  std::vector<int> refined_pairs;      // the pairs with ``refined`` set, for inherit
};

enum class Verdict { kFree, kSplit, kContact };
// How far a state's bound on a pair is refined: not by coal, by the hulls (enough for the
// segment it was asked for, not necessarily for shorter ones), to the distance itself.
constexpr char kHull = 1, kExact = 2;

// Cells of the joint coordinates a body's pose depends on (a box of ``width`` about
// ``(i + 0.5)·width`` per coordinate), each found clear of one voxel field or not at its
// centre: clear when, with the margin grown by ``motion`` (how far any point of the body
// moves within the cell: reach · width / 2 summed over the coordinates), its surface meets
// no voxel and holds none and it lies in none. Then at every state of the cell its surface
// keeps the margin from the voxels, and what lies inside what cannot change without the
// surfaces meeting: the state's own test would find it clear. A cell of more than
// kEagerCoords coordinates gets its verdict the second time a state falls in it (the first
// only enters it in the table): it is narrow along each (the motion is shared among them),
// neighbouring states of a motion seldom share it, and a state met once is cheaper tested
// on its own than with a verdict at the cell's grown margin first. A cell not clear keeps a
// triangle to try first (Checker::free): the last that hit in it; and, once a state of it
// needs its triangles walked, the list of those that meet a voxel at the cell's centre with
// the margin grown by ``motion``: no other comes within the margin of a voxel anywhere in
// the cell (each point of it stays within ``motion`` of where it is at the centre), so a
// state there tests those alone, without the tree.
// A cell's key: 21 bits a coordinate (its cell index, offset to be positive).
using CellKey = unsigned __int128;
static_assert(21 * kCellCoords < 128, "a cell key holds every coordinate's index");
struct Cell {
  bool made = false;  // its verdict found (clear, hit)
  bool clear = false;
  int hit = -1;   // a triangle to try first (-1: none)
  int list = -1;  // its triangles' first entry in Checker::cell_lists_; -1: not made yet
  int count = 0;  // and how many
};
// The cells met so far by key, in one open-addressing table (linear probing, at most half
// full): a lookup is one or two cache lines, not a bucket and a node. A pointer into it
// holds until the next insert.
class CellTable {
 public:
  size_t size() const { return count_; }

  Cell* find(CellKey key) {
    if (keys_.empty()) return nullptr;
    for (size_t i = slot(key);; i = (i + 1) & (keys_.size() - 1)) {
      if (keys_[i] == key + 1) return &cells_[i];
      if (keys_[i] == 0) return nullptr;
    }
  }

  Cell* insert(CellKey key, const Cell& cell) {  // key not in the table
    if (2 * (count_ + 1) > keys_.size()) grow();
    size_t i = slot(key);
    while (keys_[i] != 0) i = (i + 1) & (keys_.size() - 1);
    keys_[i] = key + 1;  // 0 marks an empty slot
    cells_[i] = cell;
    ++count_;
    return &cells_[i];
  }

 private:
  std::vector<CellKey> keys_;
  std::vector<Cell> cells_;
  size_t count_ = 0;

  size_t slot(CellKey key) const {
    uint64_t folded =
        static_cast<uint64_t>(key) ^ static_cast<uint64_t>(key >> 64) * 0xC2B2AE3D27D4EB4FULL;
    return (folded * 0x9E3779B97F4A7C15ULL >> 20) & (keys_.size() - 1);
  }

  void grow() {
    std::vector<CellKey> keys = std::move(keys_);
    std::vector<Cell> cells = std::move(cells_);
    keys_.assign(std::max<size_t>(64, 2 * keys.size()), 0);
    cells_.assign(keys_.size(), Cell());
    count_ = 0;
    for (size_t i = 0; i < keys.size(); ++i)
      if (keys[i] != 0) insert(keys[i] - 1, cells[i]);
  }
};

struct Cells {
  std::vector<int> coords;  // none: no cells for this (body, field)
  std::vector<double> width;
  double motion = 0;
  CellTable cells;
  size_t made = 0;    // how many of them have their verdict
  bool lazy = false;  // verdicts at a cell's second query (more than kEagerCoords coordinates)
};

void require(bool ok, const std::string& what) {
  if (!ok) throw std::invalid_argument(what);
}

std::shared_ptr<coal::CollisionGeometry> make_hull(const Array<double>& vertices,
                                                   const Array<int>& faces) {
  require(vertices.ndim() == 2 && vertices.shape(1) == 3 && vertices.shape(0) >= 4,
          "hull: vertices must be (V >= 4, 3)");
  require(faces.ndim() == 2 && faces.shape(1) == 3, "hull: faces must be (F, 3)");
  auto v = vertices.unchecked<2>();
  auto f = faces.unchecked<2>();
  auto points = std::make_shared<std::vector<coal::Vec3s>>();
  for (py::ssize_t i = 0; i < v.shape(0); ++i) points->emplace_back(v(i, 0), v(i, 1), v(i, 2));
  auto triangles = std::make_shared<std::vector<coal::Triangle>>();
  for (py::ssize_t i = 0; i < f.shape(0); ++i) {
    for (int k = 0; k < 3; ++k)
      require(f(i, k) >= 0 && f(i, k) < v.shape(0), "hull: face index out of range");
    triangles->emplace_back(f(i, 0), f(i, 1), f(i, 2));
  }
  return std::make_shared<coal::Convex<coal::Triangle>>(points, static_cast<unsigned>(v.shape(0)),
                                                        triangles,
                                                        static_cast<unsigned>(f.shape(0)));
}

std::shared_ptr<coal::CollisionGeometry> make_geometry(const std::string& kind,
                                                       const std::vector<double>& p,
                                                       const Array<double>& vertices,
                                                       const Array<int>& faces) {
  auto count = [&](size_t n) {
    require(p.size() == n, kind + ": expected " + std::to_string(n) + " parameters");
  };
  if (kind == "box") return count(3), std::make_shared<coal::Box>(p[0], p[1], p[2]);
  if (kind == "sphere") return count(1), std::make_shared<coal::Sphere>(p[0]);
  if (kind == "cylinder") return count(2), std::make_shared<coal::Cylinder>(p[0], p[1]);
  if (kind == "capsule") return count(2), std::make_shared<coal::Capsule>(p[0], p[1]);
  require(kind == "mesh", "unknown shape kind " + kind);
  require(vertices.ndim() == 2 && vertices.shape(1) == 3, "mesh: vertices must be (V, 3)");
  require(faces.ndim() == 2 && faces.shape(1) == 3, "mesh: faces must be (F, 3)");
  auto v = vertices.unchecked<2>();
  auto f = faces.unchecked<2>();
  std::vector<coal::Vec3s> points(v.shape(0));
  for (py::ssize_t i = 0; i < v.shape(0); ++i) points[i] = coal::Vec3s(v(i, 0), v(i, 1), v(i, 2));
  std::vector<coal::Triangle> triangles(f.shape(0));
  for (py::ssize_t i = 0; i < f.shape(0); ++i) {
    for (int k = 0; k < 3; ++k)
      require(f(i, k) >= 0 && f(i, k) < v.shape(0), "mesh: face index out of range");
    triangles[i] = coal::Triangle(f(i, 0), f(i, 1), f(i, 2));
  }
  auto mesh = std::make_shared<coal::BVHModel<coal::OBBRSS>>();
  mesh->beginModel(static_cast<unsigned>(triangles.size()), static_cast<unsigned>(points.size()));
  mesh->addSubModel(points, triangles);
  mesh->endModel();
  return mesh;
}

Mat3 mat3(const Array<double>& a) {
  require(a.size() == 9, "a rotation must be 3x3");
  const double* d = a.data();
  Mat3 m;
  m << d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7], d[8];
  return m;
}

Vec3 vec3(const Array<double>& a) {
  require(a.size() == 3, "a vector must have 3 entries");
  return Vec3(a.data()[0], a.data()[1], a.data()[2]);
}

// A triangle (a, b, c) prepared for overlap tests against many axis-aligned cubes (closed
// sets): the separating-axis test of Akenine-Möller (2001), the cubes' three axes, the
// triangle's normal, the nine edge cross products, the normal before the edges (of the
// voxels about a triangle, most lie off its plane).
struct TriangleBox {
  Vec3 a, b, c, lo, hi, n;
  Vec3 e[3];
  double n1;  // |n|₁

  TriangleBox(const Vec3& a_, const Vec3& b_, const Vec3& c_)
      : a(a_), b(b_), c(c_), lo(a.cwiseMin(b).cwiseMin(c)), hi(a.cwiseMax(b).cwiseMax(c)),
        e{b - a, c - b, a - c} {
    n = e[0].cross(e[1]);
    n1 = n.cwiseAbs().sum();
  }

  // Whether the triangle meets the cube of centre ``centre`` and half-size ``h``.
  bool overlaps(const Vec3& centre, double h) const {
    if (((lo - centre).array() > h).any() || ((hi - centre).array() < -h).any()) return false;
    Vec3 pa = a - centre;
    if (std::abs(n.dot(pa)) > h * n1) return false;
    Vec3 pb = b - centre, pc = c - centre;
    for (const Vec3& edge : e) {
      // The axes unit_i × edge: (0, -e_z, e_y), (e_z, 0, -e_x), (-e_y, e_x, 0).
      double ax = std::abs(edge[0]), ay = std::abs(edge[1]), az = std::abs(edge[2]);
      auto apart = [&](double qa, double qb, double qc, double r) {
        return std::min({qa, qb, qc}) > r || std::max({qa, qb, qc}) < -r;
      };
      if (apart(edge[2] * -pa[1] + edge[1] * pa[2], edge[2] * -pb[1] + edge[1] * pb[2],
                edge[2] * -pc[1] + edge[1] * pc[2], h * (az + ay)) ||
          apart(edge[2] * pa[0] - edge[0] * pa[2], edge[2] * pb[0] - edge[0] * pb[2],
                edge[2] * pc[0] - edge[0] * pc[2], h * (az + ax)) ||
          apart(edge[0] * pa[1] - edge[1] * pa[0], edge[0] * pb[1] - edge[1] * pb[0],
                edge[0] * pc[1] - edge[1] * pc[0], h * (ay + ax)))
        return false;
    }
    return true;
  }
};

// Summed volumes of a 0/1 grid (nx, ny, nz), padded with a zero plane in front of each axis.
std::vector<int32_t> summed(const std::vector<char>& mask, int nx, int ny, int nz) {
  std::vector<int32_t> s(static_cast<size_t>(nx + 1) * (ny + 1) * (nz + 1), 0);
  auto at = [&](int x, int y, int z) -> int32_t& {
    return s[(static_cast<size_t>(x) * (ny + 1) + y) * (nz + 1) + z];
  };
  for (int x = 1; x <= nx; ++x)
    for (int y = 1; y <= ny; ++y)
      for (int z = 1; z <= nz; ++z)
        at(x, y, z) = mask[(static_cast<size_t>(x - 1) * ny + (y - 1)) * nz + (z - 1)] +
                      at(x - 1, y, z) + at(x, y - 1, z) + at(x, y, z - 1) - at(x - 1, y - 1, z) -
                      at(x - 1, y, z - 1) - at(x, y - 1, z - 1) + at(x - 1, y - 1, z - 1);
  return s;
}

// A mesh's vertices (V, 3) and faces (F, 3) as a triangle tree.
TriangleTree triangle_tree(const Array<double>& vertices, const Array<int>& faces) {
  require(vertices.ndim() == 2 && vertices.shape(1) == 3, "vertices must be (V, 3)");
  require(faces.ndim() == 2 && faces.shape(1) == 3, "faces must be (F, 3)");
  auto v = vertices.unchecked<2>();
  auto f = faces.unchecked<2>();
  std::vector<Vec3> vs;
  for (py::ssize_t i = 0; i < v.shape(0); ++i) vs.emplace_back(v(i, 0), v(i, 1), v(i, 2));
  std::vector<std::array<int, 3>> ts;
  for (py::ssize_t i = 0; i < f.shape(0); ++i) {
    for (int k = 0; k < 3; ++k)
      require(f(i, k) >= 0 && f(i, k) < v.shape(0), "face index out of range");
    ts.push_back({f(i, 0), f(i, 1), f(i, 2)});
  }
  return TriangleTree(std::move(vs), std::move(ts));
}

// Whether a point (the body's frame) lies inside the body: exactly for a primitive, by
// its triangle tree for a mesh.
bool inside(const Body& body, const Vec3& p) {
  const std::vector<double>& k = body.params;
  if (body.kind == "box") return std::abs(p[0]) <= k[0] / 2 && std::abs(p[1]) <= k[1] / 2 &&
                                 std::abs(p[2]) <= k[2] / 2;
  if (body.kind == "sphere") return p.norm() <= k[0];
  if (body.kind == "cylinder") return p.head<2>().norm() <= k[0] && std::abs(p[2]) <= k[1] / 2;
  if (body.kind == "capsule") {
    double z = std::clamp(p[2], -k[1] / 2, k[1] / 2);
    return (p - Vec3(0, 0, z)).norm() <= k[0];
  }
  return body.tree.inside(p);
}

// How far a primitive body (box, sphere, cylinder or capsule: symmetric about its origin)
// reaches along direction w (its frame, any length): the largest w·x over the body.
double support(const Body& body, const Vec3& w) {
  const std::vector<double>& k = body.params;
  if (body.kind == "box")
    return (std::abs(w[0]) * k[0] + std::abs(w[1]) * k[1] + std::abs(w[2]) * k[2]) / 2;
  if (body.kind == "sphere") return k[0] * w.norm();
  if (body.kind == "cylinder") return k[0] * w.head<2>().norm() + k[1] / 2 * std::abs(w[2]);
  return k[0] * w.norm() + k[1] / 2 * std::abs(w[2]);  // capsule
}

// The point of a primitive body nearest p (its frame); p itself where it lies inside.
Vec3 nearest(const Body& body, const Vec3& p) {
  const std::vector<double>& k = body.params;
  if (body.kind == "box") {
    Vec3 half = Vec3(k[0], k[1], k[2]) / 2;
    return p.cwiseMax(-half).cwiseMin(half);
  }
  if (body.kind == "sphere") return p.norm() <= k[0] ? p : Vec3(p * (k[0] / p.norm()));
  if (body.kind == "cylinder") {
    Vec3 q(p[0], p[1], std::clamp(p[2], -k[1] / 2, k[1] / 2));
    double radial = p.head<2>().norm();
    if (radial > k[0]) q.head<2>() *= k[0] / radial;
    return q;
  }
  Vec3 axis(0, 0, std::clamp(p[2], -k[1] / 2, k[1] / 2)), d = p - axis;  // capsule
  return d.norm() <= k[0] ? p : Vec3(axis + d * (k[0] / d.norm()));
}

// A lower bound on the distance from the ball (c, r) (body b's frame) to body b: exact for
// a primitive, to the body's local box for a mesh (the box holds it); negative on overlap.
double ball_gap(const Body& body, const Vec3& p, double r) {
  const std::vector<double>& k = body.params;
  if (body.kind == "box")
    return (p.cwiseAbs() - Vec3(k[0], k[1], k[2]) / 2).cwiseMax(0.0).norm() - r;
  if (body.kind == "sphere") return p.norm() - k[0] - r;
  if (body.kind == "cylinder") {
    double radial = std::max(p.head<2>().norm() - k[0], 0.0);
    double axial = std::max(std::abs(p[2]) - k[1] / 2, 0.0);
    return std::hypot(radial, axial) - r;
  }
  if (body.kind == "capsule") {
    double z = std::clamp(p[2], -k[1] / 2, k[1] / 2);
    return (p - Vec3(0, 0, z)).norm() - k[0] - r;
  }
  return ((p - body.center).cwiseAbs() - body.half).cwiseMax(0.0).norm() - r;
}

class Checker {
 public:
  // ``margin``: bodies nearer than this count as colliding. coal's boolean collision test
  // can miss contacts a few tens of µm deep that its distance and python-fcl find (a
  // cylinder grazing a mesh); a margin above that keeps every answer on the safe side.
  Checker(int nq, double margin) : nq_(nq), margin_(margin), request_(coal::NO_REQUEST, 1) {
    require(margin >= 0, "margin must not be negative");
    request_.security_margin = margin;
    joints_.push_back(Joint{-1, -1, false, Mat3::Identity(), Vec3::Zero(), Vec3::Zero()});
  }

  // Joints in pinocchio's order, after the universe (joint 0): parent, first coordinate,
  // placement and axis in the joint's own frame.
  void add_joint(int parent, int idx_q, bool revolute, const Array<double>& rot,
                 const Array<double>& trans, const Array<double>& axis) {
    Lock lock(busy_);
    require(parent >= 0 && parent < static_cast<int>(joints_.size()), "joint: bad parent");
    require(idx_q >= 0 && idx_q < nq_, "joint: bad idx_q");
    Mat3 r = mat3(rot), k;
    Vec3 u = vec3(axis);
    require(u.norm() > 0, "joint: zero axis");
    Vec3 n = u.normalized();
    k << 0, -n.z(), n.y(), n.z(), 0, -n.x(), -n.y(), n.x(), 0;
    joints_.push_back(Joint{parent, idx_q, revolute, r, vec3(trans), u, r * k, r * k * k});
  }

  // A body on a joint (robot, joint >= 0) or fixed in the world (joint = -1), robot bodies
  // first; returns its index. A mesh comes with its convex hull (hull_vertices, hull_faces).
  int add_body(int joint, const Array<double>& rot, const Array<double>& trans,
               const Array<double>& center, const Array<double>& half, const std::string& kind,
               const std::vector<double>& params, const Array<double>& vertices,
               const Array<int>& faces, const Array<double>& hull_vertices,
               const Array<int>& hull_faces, bool hull_exact) {
    Lock lock(busy_);
    require(joint >= -1 && joint < static_cast<int>(joints_.size()), "body: bad joint");
    require(joint == -1 || bodies_.empty() || bodies_.back().joint >= 0,
            "body: robot bodies come before the environment's");
    auto geometry = make_geometry(kind, params, vertices, faces);
    auto hull = kind == "mesh" ? make_hull(hull_vertices, hull_faces) : geometry;
    Vec3 anchor = kind == "mesh" ? Vec3(vertices.at(0, 0), vertices.at(0, 1), vertices.at(0, 2))
                                 : vec3(center);
    bodies_.push_back(Body{joint, mat3(rot), vec3(trans), vec3(center), vec3(half), geometry,
                           hull, kind != "mesh" || hull_exact, anchor, {}, kind, params});
    bodies_.back().radius = bodies_.back().half.norm();
    if (kind == "mesh" && joint > 0) {  // moving robot bodies meet voxels triangle by triangle
      Body& body = bodies_.back();
      body.tree = triangle_tree(vertices, faces);
      size_t n = body.tree.vertices.size(), step = (n + kSurfacePoints - 1) / kSurfacePoints;
      for (size_t i = 0; i < n; i += step) body.surface_points.push_back(body.tree.vertices[i]);
    }
    if (joint >= 0) n_robot_ = static_cast<int>(bodies_.size());
    return static_cast<int>(bodies_.size()) - 1;
  }

  // Spheres (S, 4: centre, radius in the body's frame) whose union holds the whole solid
  // body, and whether each centre lies inside it: then a pair or a voxel field the spheres
  // keep clear of (by the margin) needs no coal call, and a voxel holding an inside centre
  // is a collision.
  void set_spheres(int body, const Array<double>& spheres, const Array<bool>& inside) {
    Lock lock(busy_);
    require(body >= 0 && body < n_robot_, "spheres: not a robot body");
    require(spheres.ndim() == 2 && spheres.shape(1) == 4 && spheres.shape(0) > 0,
            "spheres must be (S > 0, 4)");
    require(inside.ndim() == 1 && inside.shape(0) == spheres.shape(0),
            "inside: one entry per sphere");
    Body& b = bodies_[body];
    auto s = spheres.unchecked<2>();
    b.sphere_centres.clear();
    b.sphere_radii.clear();
    for (py::ssize_t i = 0; i < s.shape(0); ++i) {
      require(s(i, 3) > 0, "spheres: radii must be positive");
      b.sphere_centres.emplace_back(s(i, 0), s(i, 1), s(i, 2));
      b.sphere_radii.push_back(s(i, 3));
    }
    std::vector<int> order;
    for (py::ssize_t i = 0; i < s.shape(0); ++i)
      if (inside.data()[i]) order.push_back(static_cast<int>(i));
    std::sort(order.begin(), order.end(),
              [&](int x, int y) { return b.sphere_radii[x] > b.sphere_radii[y]; });
    b.witnesses.clear();
    for (size_t i = 0; i < order.size() && i < kWitnesses; ++i)
      b.witnesses.push_back(b.sphere_centres[order[i]]);
    std::vector<SphereTree::Node> leaves;
    for (size_t i = 0; i < b.sphere_centres.size(); ++i)
      leaves.push_back({b.sphere_centres[i], b.sphere_radii[i]});
    b.spheres = SphereTree(std::move(leaves));
  }

  // Whether the spheres are tried before coal (on by default; off only to measure them).
  bool use_spheres = true;
  // Whether voxel clearance cells and the triangles that hit last are tried (Cells; on by
  // default; off to measure them and to compare answers).
  bool use_cells = true;

  // How many voxel clearance cells have their verdict, over all (body, voxel field) pairs.
  size_t cell_count() const {
    Lock lock(busy_);
    size_t n = 0;
    for (const Cells& c : cells_) n += c.made;
    return n;
  }

  // The pairs to check, in the order to check them (again to reorder them: voxel fields stay).
  void set_pairs(const Array<int>& pairs) {
    Lock lock(busy_);
    require(pairs.ndim() == 2 && pairs.shape(1) == 2, "pairs must be (P, 2)");
    auto p = pairs.unchecked<2>();
    pairs_.clear();
    colliders_.clear();
    distances_.clear();
    hull_distances_.clear();
    slot_.clear();
    for (py::ssize_t k = 0; k < p.shape(0); ++k) {
      int a = p(k, 0), b = p(k, 1);
      require(a >= 0 && b >= 0 && a < n_bodies() && b < n_bodies(), "pair: bad body");
      pairs_.emplace_back(a, b);
      colliders_.emplace_back(bodies_[a].geometry.get(), bodies_[b].geometry.get());
      distances_.emplace_back(bodies_[a].geometry.get(), bodies_[b].geometry.get());
      hull_distances_.emplace_back(bodies_[a].hull.get(), bodies_[b].hull.get());
      slot_.emplace_back(std::min(a, n_robot_), std::min(b, n_robot_));
    }
    rot_.resize(bodies_.size());
    pos_.resize(bodies_.size());
    lo_.resize(bodies_.size());
    hi_.resize(bodies_.size());
    centre_.resize(bodies_.size());
    joint_rot_.resize(joints_.size());
    joint_pos_.resize(joints_.size());
    joint_rot_[0].setIdentity();  // the universe
    joint_pos_[0].setZero();
    for (size_t i = 0; i < bodies_.size(); ++i)
      if (bodies_[i].joint < 0) place(i, Mat3::Identity(), Vec3::Zero());
    // Per robot body, its pairs with the (fixed) environment in a tree of the environment
    // bodies' boxes; the other pairs (robot with robot) in a list.
    std::vector<std::vector<BoxTree::Item>> items(n_robot_);
    robot_pairs_.clear();
    for (size_t k = 0; k < pairs_.size(); ++k) {
      auto [a, b] = pairs_[k];
      bool fixed_a = bodies_[a].joint < 0, fixed_b = bodies_[b].joint < 0;
      if (fixed_a != fixed_b) {
        int fixed = fixed_a ? a : b;
        items[fixed_a ? b : a].push_back({lo_[fixed], hi_[fixed], static_cast<int>(k)});
      } else {
        robot_pairs_.push_back(static_cast<int>(k));
      }
    }
    env_trees_.clear();
    for (auto& list : items) env_trees_.emplace_back(std::move(list));
    ready_ = true;
  }

  // Obstacle voxels (robots.voxels.VoxelField), after set_pairs: ``mask`` (nx, ny, nz), the
  // grid's min corner and pitch, the triangles of the voxels' boundary surface and one voxel
  // (i, j, k) of each connected set of them. Every
  // moving robot body is checked against them, and certified clear of them: each (body,
  // voxels) is one more distance pair, ``clear`` its lower bound where no voxel lies that
  // near the body's box (robots.collision.VOXEL_CLEAR).
  void add_voxels(const Array<bool>& mask, const Array<double>& origin, double size,
                  const Array<double>& vertices, const Array<int>& faces,
                  const Array<int>& anchors, const Array<float>& distances, double clear) {
    Lock lock(busy_);
    require(ready_, "set_pairs first");
    require(mask.ndim() == 3, "voxels: mask must be (nx, ny, nz)");
    require(size > 0 && clear >= 0, "voxels: size must be positive, clear not negative");
    require(faces.shape(0) > 0, "voxels: an empty field blocks nothing; leave it out");
    require(anchors.ndim() == 2 && anchors.shape(1) == 3, "voxels: anchors must be (K, 3)");
    require(mask.size() < (int64_t{1} << 31), "voxels: at most 2^31 voxels");
    Voxels v;
    v.nx = static_cast<int>(mask.shape(0));
    v.ny = static_cast<int>(mask.shape(1));
    v.nz = static_cast<int>(mask.shape(2));
    v.origin = vec3(origin);
    v.size = size;
    v.inv = 1 / size;
    v.mask.assign(mask.data(), mask.data() + mask.size());
    v.anchors.assign(v.mask.size(), 0);
    auto a = anchors.unchecked<2>();
    for (py::ssize_t i = 0; i < a.shape(0); ++i) {
      require(a(i, 0) >= 0 && a(i, 0) < v.nx && a(i, 1) >= 0 && a(i, 1) < v.ny && a(i, 2) >= 0 &&
                  a(i, 2) < v.nz && v.mask[v.at(a(i, 0), a(i, 1), a(i, 2))],
              "voxels: an anchor must be an obstacle voxel");
      v.anchors[v.at(a(i, 0), a(i, 1), a(i, 2))] = 1;
      v.anchor_list.push_back(v.at(a(i, 0), a(i, 1), a(i, 2)));
    }
    std::sort(v.anchor_list.begin(), v.anchor_list.end());
    v.anchor_list.erase(std::unique(v.anchor_list.begin(), v.anchor_list.end()),
                        v.anchor_list.end());
    v.words = (v.nz + 63) / 64;
    v.bits.assign(static_cast<size_t>(v.nx) * v.ny * v.words, 0);
    for (int x = 0; x < v.nx; ++x)
      for (int y = 0; y < v.ny; ++y)
        for (int z = 0; z < v.nz; ++z)
          if (v.mask[v.at(x, y, z)])
            v.bits[(static_cast<size_t>(x) * v.ny + y) * v.words + z / 64] |= uint64_t{1} << (z % 64);
    v.sums = summed(v.mask, v.nx, v.ny, v.nz);
    v.anchor_sums = summed(v.anchors, v.nx, v.ny, v.nz);
    v.surface = make_geometry("mesh", {}, vertices, faces);
    v.clear = clear;
    require(distances.size() == mask.size(), "voxels: distances must be shaped as the mask");
    v.distances.assign(distances.data(), distances.data() + distances.size());
    v.near = Eighths(v.nx, v.ny, v.nz, v.origin, v.size, v.distances);
    voxels_.push_back(std::move(v));
    int f = static_cast<int>(voxels_.size()) - 1;
    for (int g = 0; g < n_robot_; ++g) {
      if (bodies_[g].joint <= 0) continue;
      vpairs_.emplace_back(g, f);
      if (bodies_[g].tree.empty())  // mesh bodies test their triangles instead
        vcolliders_.emplace_back(std::in_place, bodies_[g].geometry.get(),
                                 voxels_[f].surface.get());
      else
        vcolliders_.emplace_back(std::nullopt);
      vdistances_.emplace_back(bodies_[g].geometry.get(), voxels_[f].surface.get());
      vhull_distances_.emplace_back(bodies_[g].hull.get(), voxels_[f].surface.get());
    }
    make_checks();
  }

  // The state check's voxels (checks_): the fields on one grid as their union, one check
  // where they were several (one lookup, one table, one triangle walk a body, not one per
  // field: whether a state collides does not ask which field it meets), per moving body
  // a check pair with its cells; the cells and the latest hits start afresh.
  void make_checks() {
    checks_.clear();
    check_fields_.clear();
    cpairs_.clear();
    cpair_fields_.clear();
    voxel_bodies_.clear();
    cells_.clear();
    last_hit_.clear();
    recent_.clear();
    cell_lists_.clear();
    for (size_t f = 0; f < voxels_.size(); ++f) {
      size_t c = 0;
      while (c < checks_.size() && !checks_[c].near.same_grid(voxels_[f].near)) ++c;
      if (c < checks_.size()) {
        checks_[c].unite(voxels_[f]);
        check_fields_[c].push_back(static_cast<int>(f));
        continue;
      }
      checks_.push_back(voxels_[f]);
      checks_.back().surface.reset();
      checks_.back().distances = {};
      check_fields_.push_back({static_cast<int>(f)});
    }
    for (int g = 0; g < n_robot_; ++g) {
      if (bodies_[g].joint <= 0) continue;
      voxel_bodies_.push_back({g, {}});
      for (size_t c = 0; c < checks_.size(); ++c) {
        voxel_bodies_.back().second.push_back(cpairs_.size());
        cpairs_.emplace_back(g, static_cast<int>(c));
        std::vector<size_t> pairs;  // the voxel pairs (g, f) of the check's fields
        for (int f : check_fields_[c])
          for (size_t k = 0; k < vpairs_.size(); ++k)
            if (vpairs_[k] == std::make_pair(g, f)) pairs.push_back(k);
        cpair_fields_.push_back(std::move(pairs));
        cells_.push_back(cells_of(g));
        last_hit_.push_back(-1);
      }
    }
  }

  bool valid(const Array<double>& q) {
    Lock lock(busy_);
    require(ready_, "set_pairs first");
    require(q.ndim() == 1 && q.shape(0) == nq_, "q must have nq entries");
    return free(q.data());
  }

  py::array_t<bool> valid_mask(const Array<double>& qs) {
    Lock lock(busy_);
    require(ready_, "set_pairs first");
    require(qs.ndim() == 2 && qs.shape(1) == nq_, "qs must be (B, nq)");
    py::array_t<bool> out(qs.shape(0));
    auto o = out.mutable_unchecked<1>();
    for (py::ssize_t b = 0; b < qs.shape(0); ++b) o(b) = free(qs.data() + b * nq_);
    return out;
  }

  // Per pair (P, 2): at how many of the configurations ``qs`` its boxes overlap, and at how
  // many of those its bodies collide; for ranking the pairs (robots.collision).
  py::array_t<int> pair_hits(const Array<double>& qs) {
    Lock lock(busy_);
    require(ready_, "set_pairs first");
    require(qs.ndim() == 2 && qs.shape(1) == nq_, "qs must be (B, nq)");
    py::array_t<int> out({static_cast<py::ssize_t>(pairs_.size()), py::ssize_t{2}});
    auto o = out.mutable_unchecked<2>();
    for (size_t k = 0; k < pairs_.size(); ++k) o(k, 0) = o(k, 1) = 0;
    for (py::ssize_t n = 0; n < qs.shape(0); ++n) {
      pose(qs.data() + n * nq_);
      for (size_t k = 0; k < pairs_.size(); ++k) {
        auto [a, b] = pairs_[k];
        if (apart(a, b)) continue;
        ++o(k, 0);
        result_.clear();
        coal::Transform3s ta(rot_[a], pos_[a]), tb(rot_[b], pos_[b]);
        o(k, 1) += colliders_[k](ta, tb, request_, result_) ? 1 : 0;
      }
    }
    return out;
  }

  // True when the polyline's states no more than ``resolution`` apart on any joint (both
  // ends of every segment included) are all free; every ``coarse``-th state is tried first.
  bool path_free(const Array<double>& path, double resolution, int coarse) {
    Lock lock(busy_);
    require(ready_, "set_pairs first");
    require(path.ndim() == 2 && path.shape(1) == nq_ && path.shape(0) >= 1, "path must be (K, nq)");
    require(resolution > 0 && coarse >= 1, "resolution and coarse must be positive");
    std::vector<double> dense = densify(path.data(), path.shape(0), resolution);
    size_t n = dense.size() / nq_;
    for (size_t i = 0; i < n; i += coarse)
      if (!free(dense.data() + i * nq_)) return false;
    for (size_t i = 0; i < n; ++i)
      if (i % coarse && !free(dense.data() + i * nq_)) return false;
    return true;
  }

  // The certificate's constants: reach (G, nq) as robots.certify.reach_radii, per coordinate
  // whether its joint turns and which joint it is, the slack and the shortest bisection step.
  void set_certificate(const Array<double>& reach, const Array<bool>& revolute,
                       const Array<int>& q_joint, double slack, double min_step) {
    Lock lock(busy_);
    require(reach.ndim() == 2 && reach.shape(0) == n_robot_ && reach.shape(1) == nq_,
            "reach must be (robot bodies, nq)");
    require(revolute.size() == nq_ && q_joint.size() == nq_, "revolute, q_joint: nq entries");
    reach_.assign(reach.data(), reach.data() + reach.size());
    revolute_.assign(revolute.data(), revolute.data() + nq_);
    q_joint_.assign(q_joint.data(), q_joint.data() + nq_);
    for (int j : q_joint_)
      require(j > 0 && j < static_cast<int>(joints_.size()), "q_joint: bad joint");
    slack_ = slack;
    min_step_ = min_step;
    certifying_ = true;
  }

  // Per configuration of ``qs``, the smallest distance between the bodies of the pairs not
  // flagged in ``skip`` (P, in the checker's pair order) and of each moving body and voxel
  // field: pairs by their boxes' gap, the hulls' distance before the exact one; 0 where
  // the configuration is not free (the margin included). What robots.validation ranks its
  // clearance samples by: coal's distances, python-fcl's within round-off.
  py::array_t<double> clearances(const Array<double>& qs, const Array<bool>& skip) {
    Lock lock(busy_);
    require(ready_, "set_pairs first");
    require(qs.ndim() == 2 && qs.shape(1) == nq_, "qs must be (B, nq)");
    require(skip.ndim() == 1 && skip.shape(0) == static_cast<py::ssize_t>(pairs_.size()),
            "skip must have one entry per pair");
    const bool* skipped = skip.data();
    py::array_t<double> out(qs.shape(0));
    auto o = out.mutable_unchecked<1>();
    std::vector<std::pair<double, int>> order;
    for (py::ssize_t n = 0; n < qs.shape(0); ++n) {
      o(n) = 0.0;
      if (!free(qs.data() + n * nq_)) continue;  // posed at this configuration by free()
      order.clear();
      for (size_t k = 0; k < pairs_.size(); ++k) {
        if (skipped[k]) continue;
        auto [a, b] = pairs_[k];
        order.emplace_back((lo_[a] - hi_[b]).cwiseMax(lo_[b] - hi_[a]).cwiseMax(0.0).norm(),
                           static_cast<int>(k));
      }
      std::sort(order.begin(), order.end());
      double best = std::numeric_limits<double>::infinity();
      for (auto [gap, k] : order) {
        if (gap >= best) break;
        auto [a, b] = pairs_[k];
        coal::Transform3s ta(rot_[a], pos_[a]), tb(rot_[b], pos_[b]);
        distance_result_.clear();
        double d = hull_distances_[k](ta, tb, distance_request_, distance_result_);
        if (d < best && !(bodies_[a].hull_exact && bodies_[b].hull_exact)) {
          distance_result_.clear();
          d = distances_[k](ta, tb, distance_request_, distance_result_);
        }
        best = std::min(best, d);
      }
      for (size_t k = 0; k < vpairs_.size(); ++k) {
        int g = vpairs_[k].first;
        Vec3 pad = Vec3::Constant(std::min(best, 1e3));
        if (!voxels_[vpairs_[k].second].any_within(lo_[g] - pad, hi_[g] + pad)) continue;
        coal::Transform3s tb(rot_[g], pos_[g]);
        distance_result_.clear();
        best = std::min(best, vdistances_[k](tb, coal::Transform3s::Identity(), distance_request_,
                                             distance_result_));
      }
      o(n) = std::max(best, 0.0);
    }
    return out;
  }

  // True when the straight segment a -> b is collision-free at every point (robots.certify).
  bool certify(const Array<double>& a, const Array<double>& b) {
    Lock lock(busy_);
    require(ready_ && certifying_, "set_pairs and set_certificate first");
    require(a.size() == nq_ && b.size() == nq_, "a, b must have nq entries");
    std::vector<double> qa(a.data(), a.data() + nq_), qb(b.data(), b.data() + nq_);
    State sa = state(qa.data()), sb = state(qb.data());
    return certify_segment(sa, sb, qa, qb);
  }

  // ------------------------------------------------------------- the motion planner

  // Which states of a straight motion motion_free tests: its coarse ones (every
  // ``coarse``-th, b included), the others, or all of them.
  enum class Pass { kCoarse, kFine, kAll };

  // Whether the straight motion a -> b is free at states no more than ``resolution`` apart on
  // any joint (b included, a not: the caller has it), every ``coarse``-th state first, those
  // in bisection order (the middle one, then the quarters' ...: a blocked motion is mostly
  // refused after a few); with ``certified`` also certified free between them
  // (robots.certify). ``pass`` picks the coarse states, the rest (and the certificate) or
  // all: a lazy search tests the coarse ones of every motion, the rest only on its path.
  bool motion_free(const double* a, const double* b, double resolution, int coarse,
                   bool certified, Pass pass = Pass::kAll) {
    double longest = 0;
    for (int i = 0; i < nq_; ++i) longest = std::max(longest, std::abs(b[i] - a[i]));
    long steps = std::max(1L, static_cast<long>(std::ceil(longest / resolution)));
    std::vector<double>& q = motion_q_;
    q.resize(nq_);
    auto at = [&](long t) {
      double f = static_cast<double>(t) / steps;
      for (int i = 0; i < nq_; ++i) q[i] = t == steps ? b[i] : a[i] + f * (b[i] - a[i]);
      return free(q.data());
    };
    if (pass != Pass::kFine) {
      long n = (steps - 1) / coarse + 1;  // the coarse states steps - c·coarse, c in [0, n)
      std::vector<std::pair<long, long>>& spans = motion_spans_;
      spans.assign(1, {0, n});
      for (size_t i = 0; i < spans.size(); ++i) {
        auto [lo, hi] = spans[i];
        long mid = lo + (hi - lo) / 2;
        if (!at(steps - mid * coarse)) return false;
        if (lo < mid) spans.emplace_back(lo, mid);
        if (mid + 1 < hi) spans.emplace_back(mid + 1, hi);
      }
      if (pass == Pass::kCoarse) return true;
    }
    for (long t = 1; t <= steps; ++t)
      if ((steps - t) % coarse && !at(t)) return false;
    if (!certified) return true;
    std::vector<double> qa(a, a + nq_), qb(b, b + nq_);
    State sa = state(qa.data()), sb = state(qb.data());
    return certify_segment(sa, sb, qa, qb);
  }

  using Clock = std::chrono::steady_clock;
  using Path = std::vector<std::vector<double>>;

  // What a search is asked: the bounds it samples, its step, its checks.
  struct Search {
    std::vector<double> low, high;
    double range, resolution;
    int coarse;
    bool certified;
    Clock::time_point deadline;
  };

  // RRT-Connect (Kuffner & LaValle 2000, as OMPL's RRTConnect: two trees, each round one
  // grown a step of at most ``range`` (Euclidean, rad) towards a sample (uniform in the near
  // box kNearShare of the time, else in the search's bounds: see kNearMargin), the other
  // then grown towards the new state until it reaches it or is blocked), lazily: a motion
  // joins a tree when its coarse states are free, the rest are tested only for the motions
  // left on a path once the trees meet (``reduced``), a blocked one cut off its tree and
  // the search going on. A search is stopped after ``checks`` motion checks and started
  // afresh from a seed of its own with twice as many, until the deadline: its times to a
  // path in clutter are heavy-tailed, and a new tree often succeeds at once where one went
  // astray.
  // The path from a to b, empty where none was found.
  Path rrt_connect(const std::vector<double>& a, const std::vector<double>& b, const Search& s,
                   uint64_t seed, double checks) {
    for (uint64_t attempt = 0;; ++attempt) {
      std::mt19937_64 rng((seed - 1 + attempt * 7919) % 4294967295ULL + 1);
      Path path = rrt_connect_once(a, b, s, rng, checks);
      if (!path.empty() || Clock::now() >= s.deadline) return path;
      checks *= 2;
    }
  }

  // Samples are drawn kNearShare of the time from the search's bounds cut to kNearMargin rad
  // beyond the start-goal range of each joint, else from all of them (every state keeps a
  // chance). Chosen on tests/bench/bench_clutter.py: in cages and narrow shelves the way
  // mostly lies near that range, and far samples grow the trees into the clutter around it;
  // there a fifth to a half fewer problems took more than 50 ms (CPU) than with uniform
  // samples (on two sets of seeds), the hardest (through a cage's window) no faster.
  static constexpr double kNearMargin = 1.0, kNearShare = 0.9;

  struct Tree {
    std::vector<double> q;  // the nodes' states, nq each
    std::vector<int> parent;
    // Per node: whether the motion from its parent has had all its states tested (the
    // search tests only the coarse ones as it grows), and whether it was cut off the tree.
    std::vector<char> tested, dead;
  };

  Path rrt_connect_once(const std::vector<double>& a, const std::vector<double>& b,
                        const Search& s, std::mt19937_64& rng, double checks) {
    Tree trees[2] = {{a, {-1}, {1}, {0}}, {b, {-1}, {1}, {0}}};
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<double> sample(nq_), step(nq_), target(nq_), near_low(nq_), near_high(nq_);
    for (int i = 0; i < nq_; ++i) {
      near_low[i] = std::max(s.low[i], std::min(a[i], b[i]) - kNearMargin);
      near_high[i] = std::min(s.high[i], std::max(a[i], b[i]) + kNearMargin);
    }
    double made = 0;
    auto nearest = [&](const Tree& t, const double* q) {
      int best = 0;
      double best_d = std::numeric_limits<double>::infinity();
      for (size_t n = 0; n < t.parent.size(); ++n) {
        if (t.dead[n]) continue;
        const double* p = &t.q[n * nq_];
        double d = 0;
        for (int i = 0; i < nq_; ++i) d += (p[i] - q[i]) * (p[i] - q[i]);
        if (d < best_d) best_d = d, best = static_cast<int>(n);
      }
      return best;
    };
    // A step from node n of t towards q, at most range long, into ``step``: whether it is q.
    auto steer = [&](const Tree& t, int n, const double* q) {
      const double* p = &t.q[n * nq_];
      double d = 0;
      for (int i = 0; i < nq_; ++i) d += (q[i] - p[i]) * (q[i] - p[i]);
      d = std::sqrt(d);
      bool reach = d <= s.range;
      for (int i = 0; i < nq_; ++i) step[i] = reach ? q[i] : p[i] + (q[i] - p[i]) * s.range / d;
      return reach;
    };
    // ``step`` as a child of node n of t where the motion's coarse states are free: its
    // index, else -1.
    auto grow = [&](Tree& t, int n) {
      ++made;
      if (!motion_free(&t.q[n * nq_], step.data(), s.resolution, s.coarse, s.certified,
                       Pass::kCoarse))
        return -1;
      t.q.insert(t.q.end(), step.begin(), step.end());
      t.parent.push_back(n);
      t.tested.push_back(0);
      t.dead.push_back(0);
      return static_cast<int>(t.parent.size()) - 1;
    };
    // Whether the motion into node n of t from its parent is free at all its states; if it
    // is not, n is cut off the tree with the nodes below it.
    auto tested = [&](Tree& t, int n) {
      if (t.tested[n]) return true;
      if (!motion_free(&t.q[t.parent[n] * nq_], &t.q[n * nq_], s.resolution, s.coarse,
                       s.certified, Pass::kFine)) {
        t.dead[n] = 1;
        for (size_t m = n + 1; m < t.parent.size(); ++m)
          if (t.dead[t.parent[m]]) t.dead[m] = 1;
        return false;
      }
      t.tested[n] = 1;
      return true;
    };
    auto stop = [&] { return made >= checks || Clock::now() >= s.deadline; };
    for (int from = 0; !stop(); from = 1 - from) {
      bool near = unit(rng) < kNearShare;
      const std::vector<double>& lo = near ? near_low : s.low;
      const std::vector<double>& hi = near ? near_high : s.high;
      for (int i = 0; i < nq_; ++i) sample[i] = lo[i] + unit(rng) * (hi[i] - lo[i]);
      Tree &t = trees[from], &other = trees[1 - from];
      int n = nearest(t, sample.data());
      steer(t, n, sample.data());
      int added = grow(t, n);
      if (added < 0) continue;
      std::copy_n(&t.q[added * nq_], nq_, target.begin());
      for (int m = nearest(other, target.data()); !stop();) {
        bool reached = steer(other, m, target.data());
        int next = grow(other, m);
        if (next < 0) break;
        if (reached) {
          Path path = from == 0 ? reduced(trees, added, next, s, tested)
                                : reduced(trees, next, added, s, tested);
          if (path.empty()) break;
          return path;
        }
        m = next;
      }
    }
    return {};
  }

  // The path through the trees, root of trees[0] to its node na, then node nb of trees[1]
  // (the same state) to its root, shortened as it is tested: each waypoint joined to the
  // farthest later one whose motion is free at all its states (vertex reduction, the
  // farthest tried first: a blocked motion costs a few states), else to the next by the
  // tree's own motion, whose states beyond the coarse ones ``tested`` tests only then (a
  // lazy search: the reduction cuts most tree motions out of a path untested). Empty where
  // a tree's motion is not free (``tested`` has cut it off its tree).
  template <typename Tested>
  Path reduced(Tree (&trees)[2], int na, int nb, const Search& s, Tested& tested) {
    std::vector<std::pair<int, int>> ways;  // the waypoints: (tree, node)
    for (int n = na; n >= 0; n = trees[0].parent[n]) ways.emplace_back(0, n);
    std::reverse(ways.begin(), ways.end());
    size_t junction = ways.size() - 1;  // na: the motion on is trees[1]'s into nb
    for (int n = trees[1].parent[nb]; n >= 0; n = trees[1].parent[n]) ways.emplace_back(1, n);
    auto q = [&](size_t i) { return &trees[ways[i].first].q[ways[i].second * nq_]; };
    Path out = {std::vector<double>(q(0), q(0) + nq_)};
    for (size_t i = 0; i + 1 < ways.size();) {
      size_t j = ways.size() - 1;
      while (j > i + 1 && !motion_free(q(i), q(j), s.resolution, s.coarse, s.certified)) --j;
      if (j == i + 1) {  // the tree's motion from i to i + 1, as that tree grew it
        bool ok = i < junction    ? tested(trees[0], ways[i + 1].second)
                  : i == junction ? tested(trees[1], nb)
                                  : tested(trees[1], ways[i].second);
        if (!ok) return {};
      }
      out.emplace_back(q(j), q(j) + nq_);
      i = j;
    }
    return out;
  }

  // Shorter paths by straight shortcuts whose motion is free (motion_free, discrete)
  // between points drawn at random along the path (as OMPL's rope shortcutting), ``tries``
  // of them, until the deadline (the search's path comes vertex-reduced: ``reduced``).
  void shortcut(Path& path, const Search& s, std::mt19937_64& rng, int tries,
                Clock::time_point deadline) {
    auto free_between = [&](const std::vector<double>& a, const std::vector<double>& b) {
      return Clock::now() < deadline &&
             motion_free(a.data(), b.data(), s.resolution, s.coarse, false);
    };
    std::uniform_real_distribution<double> unit(0.0, 1.0);
    std::vector<double> p(nq_), q(nq_);
    for (int k = 0; k < tries && path.size() > 2 && Clock::now() < deadline; ++k) {
      // Two points on different segments i < j, at fractions u, v along them.
      std::uniform_int_distribution<size_t> segment(0, path.size() - 2);
      size_t i = segment(rng), j = segment(rng);
      if (i == j) continue;
      if (i > j) std::swap(i, j);
      double u = unit(rng), v = unit(rng);
      for (int d = 0; d < nq_; ++d) {
        p[d] = path[i][d] + u * (path[i + 1][d] - path[i][d]);
        q[d] = path[j][d] + v * (path[j + 1][d] - path[j][d]);
      }
      if (!free_between(p, q)) continue;
      Path next(path.begin(), path.begin() + i + 1);
      next.push_back(p);
      next.push_back(q);
      next.insert(next.end(), path.begin() + j + 1, path.end());
      path = std::move(next);
    }
  }

  // Whether every segment of the path is certified free (robots.certify).
  bool certified(const Path& path) {
    if (path.size() < 2) return true;
    // A waypoint's state (its pairs' bounds, refined by the segment before) serves the
    // segment after it too.
    State sa = state(path[0].data());
    for (size_t i = 0; i + 1 < path.size(); ++i) {
      State sb = state(path[i + 1].data());
      if (!certify_segment(sa, sb, path[i], path[i + 1])) return false;
      sa = std::move(sb);
    }
    return true;
  }

  // The motion planner's one call (robots.motion): RRT-Connect from a to b with discrete
  // motion checks (lazy, its path vertex-reduced), its path then certified segment by
  // segment; where that fails and time is left, a search that certifies every motion it
  // accepts; then, for ``simplify_time`` seconds at most, shortcuts (``tries`` random
  // ones). Returns the path (K, nq; none: 0 rows), the search's and the simplification's
  // seconds, and why there is no path.
  py::tuple plan(const Array<double>& start, const Array<double>& goal, const Array<double>& low,
                 const Array<double>& high, double range, double resolution, int coarse,
                 uint64_t seed, double checks, double time_limit, double simplify_time,
                 int tries) {
    require(ready_ && certifying_, "set_pairs and set_certificate first");
    for (const auto* v : {&start, &goal, &low, &high})
      require(v->ndim() == 1 && v->shape(0) == nq_, "start, goal, low, high: nq entries each");
    require(range > 0 && resolution > 0 && coarse >= 1 && checks >= 1 && seed >= 1,
            "range, resolution, coarse, checks and seed must be positive");
    require(time_limit > 0 && simplify_time >= 0 && tries >= 0, "bad time limit or tries");
    auto vec = [&](const Array<double>& v) { return std::vector<double>(v.data(), v.data() + nq_); };
    std::vector<double> a = vec(start), b = vec(goal), lo = vec(low), hi = vec(high);
    Path path;
    std::string detail;
    double planning = 0, simplifying = 0;
    {
      // No Python object is touched until the path is found: the GIL is free for other
      // threads meanwhile, this checker's other calls waiting (busy_).
      py::gil_scoped_release release;
      Lock lock(busy_);
      Clock::time_point began = Clock::now();
      auto seconds = [](Clock::time_point from) {
        return std::chrono::duration<double>(Clock::now() - from).count();
      };
      Search s{lo, hi, range, resolution, coarse, false,
               began + std::chrono::duration_cast<Clock::duration>(
                           std::chrono::duration<double>(time_limit))};
      // Discrete search (its path vertex-reduced); the path shortened discretely; the short
      // path certified, else the search's own, else a search certifying every motion it
      // accepts (its path shortened and certified again, else kept as it is: certified).
      path = rrt_connect(a, b, s, seed, checks);
      planning = seconds(began);
      bool unchanged = false;  // the last shortened path was the one found
      auto shortened = [&](const Path& found) {
        Clock::time_point from = Clock::now();
        Path out = found;
        if (simplify_time > 0) {
          std::mt19937_64 rng(seed);
          shortcut(out, s, rng, tries,
                   from + std::chrono::duration_cast<Clock::duration>(
                              std::chrono::duration<double>(simplify_time)));
        }
        unchanged = out == found;
        bool ok = certified(out);
        simplifying += seconds(from);
        return ok ? out : Path();
      };
      if (!path.empty()) {
        Path best = shortened(path);
        if (!best.empty()) {
          path = std::move(best);
        } else if (unchanged || !certified(path)) {
          path.clear();
          if (Clock::now() >= s.deadline) {
            detail = "the path found is not free between its checks and no time is left";
          } else {
            Clock::time_point again = Clock::now();
            s.certified = true;
            path = rrt_connect(a, b, s, seed, checks);
            planning += seconds(again);
            s.certified = false;
            if (!path.empty()) {
              Path shorter = shortened(path);
              if (!shorter.empty()) path = std::move(shorter);
            }
          }
        }
      }
    }
    py::array_t<double> out({static_cast<py::ssize_t>(path.size()), static_cast<py::ssize_t>(nq_)});
    auto o = out.mutable_unchecked<2>();
    for (size_t k = 0; k < path.size(); ++k)
      for (int i = 0; i < nq_; ++i) o(k, i) = path[k][i];
    return py::make_tuple(out, planning, simplifying, detail);
  }

  int n_bodies() const { return static_cast<int>(bodies_.size()); }

 private:
  using Lock = std::lock_guard<std::mutex>;
  // Held by every call: plan runs without the GIL, so another Python thread could call in.
  mutable std::mutex busy_;
  int nq_, n_robot_ = 0;
  double margin_;
  bool ready_ = false, certifying_ = false;
  std::vector<coal::ComputeDistance> distances_, hull_distances_;
  std::vector<std::pair<int, int>> slot_;  // per pair: robot bodies, the environment as G
  std::vector<double> reach_;
  std::vector<char> revolute_;
  std::vector<int> q_joint_;
  double slack_ = 0, min_step_ = 0;
  coal::DistanceRequest distance_request_;
  coal::DistanceResult distance_result_;
  std::vector<Joint> joints_;
  std::vector<Body> bodies_;
  std::vector<std::pair<int, int>> pairs_;
  std::vector<coal::ComputeCollision> colliders_;
  coal::CollisionRequest request_;
  coal::CollisionResult result_;
  std::vector<Voxels> voxels_;
  std::vector<std::pair<int, int>> vpairs_;  // (moving robot body, voxel field)
  // The state check's (make_checks): the fields on a grid as one, and per check its fields;
  // the check pairs (moving robot body, check), per check pair the voxel pairs of its
  // fields; per moving body its check pairs.
  std::vector<Voxels> checks_;
  std::vector<std::vector<int>> check_fields_;
  std::vector<std::pair<int, int>> cpairs_;
  std::vector<std::vector<size_t>> cpair_fields_;
  std::vector<std::pair<int, std::vector<size_t>>> voxel_bodies_;
  std::vector<std::optional<coal::ComputeCollision>> vcolliders_;  // primitive bodies
  std::vector<coal::ComputeDistance> vdistances_, vhull_distances_;
  std::vector<Mat3> joint_rot_, rot_;
  mutable std::vector<std::pair<Vec3, double>> near_;  // spheres_apart's scratch
  std::vector<size_t> unsure_;         // free's voxel pairs left to their triangles
  std::vector<BoxTree> env_trees_;     // per robot body: its pairs with the environment
  std::vector<int> robot_pairs_;       // the pairs of two robot bodies
  std::vector<int> near_pairs_;        // near_pairs' answer
  std::vector<int> cert_near_;         // segment's environment pairs near a body's sweep
  std::vector<double> dq_, moves_;     // body_motion's answer (moves_) and scratch
  std::vector<std::tuple<double, int, double>> short_pairs_;  // segment's (total, pair, need)
  struct Midpoint {
    std::vector<double> q;
    State state;
  };
  std::vector<std::unique_ptr<Midpoint>> midpoints_;  // certify_segment's, per depth
  std::vector<Cells> cells_;           // per check pair (cell_entry)
  std::vector<int> last_hit_;          // per check pair: the triangle that hit last, or -1
  std::vector<int*> unsure_hit_;       // per unsure_ entry: where its hitting triangle goes
  std::vector<Cell*> unsure_cell_;     // per unsure_ entry: its cell (nullptr: none)
  std::vector<int> cell_lists_;        // the cells' lists of triangles (Cell::list)
  // A voxel test that found a colliding state: its voxel pair, and its mesh triangle or
  // (triangle -1) a point of the body (its frame) that lay in a voxel.
  struct RecentHit {
    int pair, triangle;
    Vec3 point;
    bool operator==(const RecentHit& o) const {
      return pair == o.pair && triangle == o.triangle && (triangle >= 0 || point == o.point);
    }
  };
  std::vector<RecentHit> recent_;  // the latest hits' tests, the latest first (kRecent)
  std::vector<double> cell_q_;         // cell_entry's scratch configuration
  std::vector<double> motion_q_;       // motion_free's scratch configuration
  std::vector<std::pair<long, long>> motion_spans_;  // and its bisection order
  std::vector<Vec3> joint_pos_, pos_, lo_, hi_, centre_;

  // The same states as robots.motion.densify: per segment, ceil(max |Δq| / resolution) steps.
  std::vector<double> densify(const double* path, py::ssize_t k, double resolution) const {
    std::vector<double> out(path, path + nq_);
    for (py::ssize_t s = 1; s < k; ++s) {
      const double *a = path + (s - 1) * nq_, *b = path + s * nq_;
      double longest = 0;
      for (int i = 0; i < nq_; ++i) longest = std::max(longest, std::abs(b[i] - a[i]));
      long steps = std::max(1L, static_cast<long>(std::ceil(longest / resolution)));
      for (long t = 1; t <= steps; ++t) {
        double f = static_cast<double>(t) / steps;
        for (int i = 0; i < nq_; ++i) out.push_back(a[i] + f * (b[i] - a[i]));
      }
    }
    return out;
  }

  void place(size_t i, const Mat3& jr, const Vec3& jp) {
    const Body& body = bodies_[i];
    rot_[i] = jr * body.rot;
    pos_[i] = jp + jr * body.trans;
    centre_[i] = pos_[i] + rot_[i] * body.center;
    Vec3 h = rot_[i].cwiseAbs() * body.half;
    lo_[i] = centre_[i] - h;
    hi_[i] = centre_[i] + h;
  }

  // Whether body a's spheres keep it farther than the margin from body b: against b's
  // shape (ball_gap) where b has no spheres, else each of a's spheres near b's box against
  // b's spheres. False when neither has spheres.
  bool spheres_apart(int a, int b) const {
    if (bodies_[a].spheres.empty()) {
      if (bodies_[b].spheres.empty()) return false;
      std::swap(a, b);
    }
    const Body &ba = bodies_[a], &bb = bodies_[b];
    double pad = margin_ + kPad;
    Mat3 rt = rot_[b].transpose();
    if (bb.spheres.empty())
      return ba.spheres.all_apart(rot_[a], pos_[a], [&](const Vec3& c, double r, bool) {
        return ball_gap(bb, rt * (c - pos_[b]), r) > pad;
      });
    std::vector<std::pair<Vec3, double>>& near = near_;
    near.clear();  // a's spheres near b's box
    ba.spheres.all_apart(rot_[a], pos_[a], [&](const Vec3& c, double r, bool leaf) {
      Vec3 p = rt * (c - pos_[b]);
      if (((p - bb.center).cwiseAbs() - bb.half).cwiseMax(0.0).norm() - r > pad) return true;
      if (leaf) near.emplace_back(c, r);
      return leaf;  // a leaf near the box is kept, not a reason to stop
    });
    for (const auto& [c, r] : near)
      if (!bb.spheres.all_apart(rot_[b], pos_[b], [&](const Vec3& d, double s, bool) {
            double reach = r + s + pad;
            return (c - d).squaredNorm() > reach * reach;
          }))
        return false;
    return true;
  }

  // Separating-axis test of two bodies' oriented boxes (Gottschalk, Lin, Manocha 1996), as
  // CollisionWorld's obb_overlap: rotation terms padded, erring towards overlap.
  bool boxes_apart(int a, int b) const {
    const Vec3 &ha = bodies_[a].half, &hb = bodies_[b].half;
    Mat3 r = rot_[a].transpose() * rot_[b];
    Vec3 t = rot_[a].transpose() * (centre_[b] - centre_[a]);
    Mat3 ar = r.cwiseAbs().array() + kPad;
    double pad = kPad + margin_;
    for (int i = 0; i < 3; ++i)
      if (std::abs(t[i]) > ha[i] + ar.row(i).dot(hb) + pad) return true;
    for (int j = 0; j < 3; ++j)
      if (std::abs(t.dot(r.col(j))) > hb[j] + ar.col(j).dot(ha) + pad) return true;
    for (int i = 0; i < 3; ++i) {
      int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
      for (int j = 0; j < 3; ++j) {
        int j1 = (j + 1) % 3, j2 = (j + 2) % 3;
        double reach = ha[i1] * ar(i2, j) + ha[i2] * ar(i1, j) + hb[j1] * ar(i, j2) +
                       hb[j2] * ar(i, j1);
        if (std::abs(t[i2] * r(i1, j) - t[i1] * r(i2, j)) > reach + pad) return true;
      }
    }
    return false;
  }

  // The pairs whose world-aligned boxes at the current pose are not apart (the margin
  // kept), in the order to check them: each robot body's environment tree queried, the
  // pairs of two robot bodies tested one by one. The pairs ``apart`` would not dismiss by
  // those boxes, without testing the hundreds that are far apart.
  const std::vector<int>& near_pairs() {
    std::vector<int>& out = near_pairs_;
    out.clear();
    double pad = kPad + margin_;
    for (int k : robot_pairs_) {
      auto [a, b] = pairs_[k];
      if (!((lo_[a].array() - hi_[b].array() > pad).any() ||
            (lo_[b].array() - hi_[a].array() > pad).any()))
        out.push_back(k);
    }
    for (int g = 0; g < n_robot_; ++g) env_trees_[g].near(lo_[g], hi_[g], pad, out);
    std::sort(out.begin(), out.end());
    return out;
  }

  // Whether two posed bodies' world-aligned or oriented boxes are apart (the margin kept).
  bool apart(int a, int b) const {
    return (lo_[a].array() - hi_[b].array() > kPad + margin_).any() ||
           (lo_[b].array() - hi_[a].array() > kPad + margin_).any() || boxes_apart(a, b);
  }

  void pose(const double* q) {
    for (size_t j = 1; j < joints_.size(); ++j) {
      const Joint& jt = joints_[j];
      const Mat3& rp = joint_rot_[jt.parent];
      joint_pos_[j] = joint_pos_[jt.parent] + rp * jt.trans;
      double v = q[jt.idx_q];
      if (jt.revolute) {
        joint_rot_[j] = rp * jt.turned(v);
      } else {
        joint_rot_[j] = rp * jt.rot;
        joint_pos_[j] += joint_rot_[j] * jt.axis * v;
      }
    }
    for (size_t i = 0; i < bodies_.size(); ++i)
      if (bodies_[i].joint >= 0) place(i, joint_rot_[bodies_[i].joint], joint_pos_[bodies_[i].joint]);
  }

  // The tests that found the latest colliding states first, each on its own body's pose
  // (recent_hits: no need to pose the whole robot where one hits), then the voxel fields'
  // cheap tests (voxel_lookups_hit), then the pairs, then the voxel tests that walk a
  // body's triangles: a state that collides with voxels is mostly settled before any pair
  // or triangle.
  bool free(const double* q) {
    if (use_cells && !recent_.empty() && recent_hits(q)) return false;
    pose(q);
    if (voxel_lookups_hit(q)) return false;
    for (int k : near_pairs()) {
      auto [a, b] = pairs_[k];
      if (boxes_apart(a, b) || (use_spheres && spheres_apart(a, b))) continue;
      result_.clear();
      coal::Transform3s ta(rot_[a], pos_[a]), tb(rot_[b], pos_[b]);
      if (colliders_[k](ta, tb, request_, result_)) return false;
    }
    if (voxel_triangles_hit(q)) return false;
    recent_.clear();  // the next states are likely free too: they pay for no recent test
    return true;
  }

  // Whether the posed state (configuration q) collides with the voxels by their cheap
  // tests: per body, the body that hit last first, one lookup clearing it of every field,
  // per field a lookup, the summed volumes, its clearance cell, points inside it and the
  // triangle that hit last there; then the vertices of the bodies still unsure. The
  // (body, field) pairs these leave unsure go to unsure_ for voxel_triangles_hit.
  bool voxel_lookups_hit(const double* q) {
    unsure_.clear();
    unsure_hit_.clear();
    unsure_cell_.clear();
    for (size_t b = 0; b < voxel_bodies_.size(); ++b) {
      const auto& [g, pairs] = voxel_bodies_[b];
      const Body& body = bodies_[g];
      for (size_t k : pairs) {
        const Voxels& v = checks_[cpairs_[k].second];
        // The ball about the body's box clear of the voxels: its surface and inside too.
        if (v.near.ball_clear(centre_[g], body.radius, kPad + margin_)) continue;
        Vec3 pad = Vec3::Constant(kPad + margin_);
        if (!v.any_within(lo_[g] - pad, hi_[g] + pad)) continue;
        // A clear cell first (no lookup can hit there), then points inside the body.
        Cell* cell = use_cells ? cell_entry(k, q) : nullptr;
        if (cell != nullptr && cell->clear) continue;
        bool hit = inside_hit(k, body.anchor);
        if (use_spheres)
          for (size_t i = 0; !hit && i < body.witnesses.size(); ++i)
            hit = inside_hit(k, body.witnesses[i]);
        int* last = cell != nullptr ? &cell->hit : &last_hit_[k];
        // The triangle that hit last (in this cell) first: nearby states mostly hit there too.
        if (!hit && use_cells && *last >= 0 &&
            triangle_touches(body.tree, *last, v, rot_[g], pos_[g], margin_)) {
          remember({static_cast<int>(k), *last, Vec3::Zero()});
          hit = true;
        }
        if (hit) {
          if (b > 0) std::swap(voxel_bodies_[b], voxel_bodies_[b - 1]);  // earlier next time
          return true;
        }
        unsure_.push_back(k);
        unsure_hit_.push_back(last);
        unsure_cell_.push_back(cell);
      }
    }
    for (size_t k : unsure_)
      for (const Vec3& p : bodies_[cpairs_[k].first].surface_points)
        if (inside_hit(k, p)) return true;
    return false;
  }

  // Whether a (body, field) pair voxel_lookups_hit left unsure collides, by its triangles
  // (touches_voxels); a triangle that hits is kept as the test to try first (recent_).
  bool voxel_triangles_hit(const double* q) {
    for (size_t i = 0; i < unsure_.size(); ++i)
      if (touches_voxels(unsure_[i], *unsure_hit_[i], unsure_cell_[i], q)) {
        if (*unsure_hit_[i] >= 0)
          remember({static_cast<int>(unsure_[i]), *unsure_hit_[i], Vec3::Zero()});
        return true;
      }
    return false;
  }

  // Whether point p of voxel pair k's body (its frame), posed, lies in an obstacle voxel of
  // the pair's field: a collision, kept as the test to try first (recent_).
  bool inside_hit(size_t k, const Vec3& p) {
    auto [g, c] = cpairs_[k];
    if (!checks_[c].contains(posed(rot_[g], pos_[g], p))) return false;
    remember({static_cast<int>(k), -1, p});
    return true;
  }

  // A hit's test kept to try first (recent_): the latest first, the oldest dropped.
  void remember(const RecentHit& hit) {
    auto it = std::find(recent_.begin(), recent_.end(), hit);
    if (it == recent_.end()) {
      if (recent_.size() < kRecent) recent_.push_back(hit);
      it = recent_.end() - 1;
      *it = hit;
    }
    std::rotate(recent_.begin(), it, it + 1);
  }

  // Whether one of recent_'s tests finds configuration q colliding (states in a batch or
  // along a motion mostly collide where one of the latest did), each on its body's pose
  // from its own joint chain; the one that hits goes first.
  bool recent_hits(const double* q) {
    int posed_body[kRecent], n = 0;
    Mat3 rots[kRecent];
    Vec3 poss[kRecent];
    for (size_t i = 0; i < recent_.size(); ++i) {
      auto [g, c] = cpairs_[recent_[i].pair];
      int j = 0;
      while (j < n && posed_body[j] != g) ++j;
      if (j == n) {
        chain_pose(g, q, rots[n], poss[n]);
        posed_body[n++] = g;
      }
      const Voxels& v = checks_[c];
      bool hit = recent_[i].triangle >= 0
                     ? triangle_touches(bodies_[g].tree, recent_[i].triangle, v, rots[j],
                                        poss[j], margin_)
                     : v.contains(posed(rots[j], poss[j], recent_[i].point));
      if (hit) {
        std::rotate(recent_.begin(), recent_.begin() + i, recent_.begin() + i + 1);
        return true;
      }
    }
    return false;
  }

  // Body against voxels at the current pose, once free's lookups are unsure: its surface
  // crossing theirs, or holding some of them. A mesh's triangle that hits goes to ``hit``.
  // A mesh of a cell (``cell``, q in it) tests its cell's list of triangles (made at the
  // first such state) instead of walking its tree.
  bool touches_voxels(size_t k, int& hit, Cell* cell, const double* q) {
    auto [g, c] = cpairs_[k];
    const Voxels& v = checks_[c];
    const TriangleTree& tree = bodies_[g].tree;
    if (!tree.empty()) {
      if (cell != nullptr && cell->list == -1) list_triangles(k, *cell, q);
      int found = cell != nullptr && cell->list >= 0
                      ? listed_touch(tree, v, cell_lists_.data() + cell->list, cell->count,
                                     rot_[g], pos_[g])
                      : triangles_touch(tree, v, rot_[g], pos_[g], margin_);
      if (found >= 0) {
        hit = found;
        return true;
      }
      return holds_voxels(g, v, rot_[g], pos_[g], lo_[g], hi_[g]);
    }
    // A primitive: apart from all the check's voxels, else field by field, coal against
    // its surface.
    if (use_spheres && primitive_apart(bodies_[g], v, rot_[g], pos_[g], lo_[g], hi_[g]))
      return false;
    for (size_t p : cpair_fields_[k]) {
      const Voxels& field = voxels_[vpairs_[p].second];
      if (use_spheres && primitive_apart(bodies_[g], field, rot_[g], pos_[g], lo_[g], hi_[g]))
        continue;
      result_.clear();
      coal::Transform3s tb(rot_[g], pos_[g]);
      if ((*vcolliders_[p])(tb, coal::Transform3s::Identity(), request_, result_) ||
          holds_voxels(g, field, rot_[g], pos_[g], lo_[g], hi_[g]))
        return true;
    }
    return false;
  }

  // Whether each obstacle voxel near a primitive body's box [lo, hi] (the body posed by r,
  // p), grown by the margin along every axis, lies apart from the body along one of a few
  // axes (separating axes: the body's extent by its support, the cube's by its half-size):
  // first the direction from the body's point nearest the voxel's centre to that centre,
  // then the body's axis, then the grid's three. Then no voxel comes within the margin of
  // it, none holds it and it holds none: coal's test of the voxels' surface is not needed.
  bool primitive_apart(const Body& body, const Voxels& v, const Mat3& r, const Vec3& p,
                       const Vec3& lo, const Vec3& hi) const {
    Vec3 pad = Vec3::Constant(margin_ + kPad);
    int a[3], b[3];
    if (!v.range(lo - pad, hi + pad, a, b)) return true;
    double h = v.size / 2 + margin_ + kPad;
    Mat3 rt = r.transpose();
    auto apart = [&](const Vec3& c, const Vec3& w) {  // cube (centre c, body frame) along w
      double reach = support(body, w) + h * (r * w).cwiseAbs().sum();
      return std::abs(w.dot(c)) > reach;
    };
    return !v.any_voxel(a, b, [&](int x, int y, int z) {
      Vec3 c = rt * (v.centre(x, y, z) - p), w = c - nearest(body, c);
      bool separated = (w.squaredNorm() > 0 && apart(c, w)) || apart(c, Vec3::UnitZ()) ||
                       apart(c, rt.col(0)) || apart(c, rt.col(1)) || apart(c, rt.col(2));
      return !separated;
    });
  }

  // Voxel pair k's entry for the cell that holds q (Cells), its verdict found at its first
  // query (at its second for a lazy pair: nullptr at the first); nullptr where the pair has
  // no cells or no room for more.
  Cell* cell_entry(size_t k, const double* q) {
    Cells& c = cells_[k];
    CellKey key;
    std::vector<double>& qc = cell_q_;
    if (!cell_centre(c, q, key, qc)) return nullptr;
    Cell* cell = c.cells.find(key);
    if (cell == nullptr) {
      if (c.cells.size() >= kCellLimit) return nullptr;
      cell = c.cells.insert(key, Cell());
      if (c.lazy) return nullptr;
    }
    if (cell->made) return cell;
    auto [g, check] = cpairs_[k];
    const Voxels& v = checks_[check];
    const Body& body = bodies_[g];
    Mat3 r;
    Vec3 p;
    chain_pose(g, qc.data(), r, p);
    double grown = margin_ + c.motion;
    Vec3 centre = posed(r, p, body.center), h = r.cwiseAbs() * body.half;
    Vec3 pad = Vec3::Constant(grown + kPad);
    cell->made = cell->clear = true;
    ++c.made;
    if (v.any_within(centre - h - pad, centre + h + pad)) {
      cell->hit = triangles_touch(body.tree, v, r, p, grown);  // a guess at where states hit
      cell->clear = cell->hit < 0 && !holds_voxels(g, v, r, p, centre - h, centre + h);
    }
    return cell;
  }

  // The key of the cell of ``c`` that holds q, and its centre (q with the cell's coordinates
  // at their cell's middle) into qc; false where ``c`` has no cells or q lies too far out.
  bool cell_centre(const Cells& c, const double* q, CellKey& key, std::vector<double>& qc) const {
    if (c.coords.empty()) return false;
    key = 0;
    qc.assign(q, q + nq_);
    for (size_t i = 0; i < c.coords.size(); ++i) {
      double index = std::floor(q[c.coords[i]] / c.width[i]);
      if (std::abs(index) >= (1 << 20)) return false;
      key = key << 21 | static_cast<CellKey>(static_cast<int64_t>(index) + (1 << 20));
      qc[c.coords[i]] = (index + 0.5) * c.width[i];
    }
    return true;
  }

  // Makes the list of triangles of voxel pair k's cell that holds q (Cell::list): those
  // triangles_touch finds at the cell's centre with the margin grown by the cell's motion,
  // all of them; none (list -2) once the checker keeps kListLimit.
  void list_triangles(size_t k, Cell& cell, const double* q) {
    const Cells& c = cells_[k];
    CellKey key;
    std::vector<double>& qc = cell_q_;
    cell.list = -2;
    if (!cell_centre(c, q, key, qc)) return;
    auto [g, check] = cpairs_[k];
    const Voxels& v = checks_[check];
    const TriangleTree& tree = bodies_[g].tree;
    Mat3 r;
    Vec3 p;
    chain_pose(g, qc.data(), r, p);
    double grown = margin_ + c.motion;
    size_t first = cell_lists_.size();
    tree.any_leaf(
        [&](const Vec3& lo, const Vec3& hi) { return node_near(v, r, p, lo, hi, grown); },
        [&](int from, int count) {
          for (int i = from; i < from + count; ++i)
            if (triangle_touches(tree, i, v, r, p, grown)) cell_lists_.push_back(i);
          return false;
        });
    if (cell_lists_.size() > kListLimit) {
      cell_lists_.resize(first);
      return;
    }
    cell.list = static_cast<int>(first);
    cell.count = static_cast<int>(cell_lists_.size() - first);
  }

  // The first of ``count`` triangles (indices into the tree) within the margin of an
  // obstacle voxel at pose (r, p), as triangles_touch tests each; -1 for none.
  int listed_touch(const TriangleTree& tree, const Voxels& v, const int* triangles, int count,
                   const Mat3& r, const Vec3& p) const {
    for (int i = 0; i < count; ++i)
      if (triangle_touches(tree, triangles[i], v, r, p, margin_)) return triangles[i];
    return -1;
  }

  // Body g's world pose at configuration q, from its own joint chain (the current state,
  // pose()'s, left as it is).
  void chain_pose(int g, const double* q, Mat3& r, Vec3& p) const {
    int chain[64], n = 0;
    for (int j = bodies_[g].joint; j > 0; j = joints_[j].parent) chain[n++] = j;
    Mat3 jr = Mat3::Identity();
    Vec3 jp = Vec3::Zero();
    while (n--) {
      const Joint& jt = joints_[chain[n]];
      jp += jr * jt.trans;
      double value = q[jt.idx_q];
      if (jt.revolute) {
        jr = jr * jt.turned(value);
      } else {
        jr = jr * jt.rot;
        jp += jr * jt.axis * value;
      }
    }
    r = jr * bodies_[g].rot;
    p = jp + jr * bodies_[g].trans;
  }

  // The cells of a moving mesh body against a voxel field (Cells), where its pose depends
  // on few enough coordinates that moved by reach the certificate's radii; none otherwise.
  Cells cells_of(int g) const {
    Cells c;
    if (!certifying_ || bodies_[g].tree.empty()) return c;
    std::vector<int> coords;
    for (int j = bodies_[g].joint; j > 0; j = joints_[j].parent) coords.push_back(joints_[j].idx_q);
    if (coords.size() > kCellCoords) return c;
    for (int i : coords) {
      double reach = reach_[g * nq_ + i];
      if (!(reach > 0) || !std::isfinite(reach) || !revolute_[i]) return c;
      c.width.push_back(2 * kCellMotion / (coords.size() * reach));
      c.motion += reach * c.width.back() / 2;
    }
    c.coords = coords;
    c.lazy = coords.size() > kEagerCoords;
    return c;
  }

  // Whether a connected set of the voxels lies wholly inside body g (its surface meeting
  // none of them): a set's anchor voxel within the body's box with its centre inside it.
  // (For a primitive coal already finds the voxels' surface inside the solid shape; the test
  // is kept for every body alike.)
  bool holds_voxels(int g, const Voxels& v, const Mat3& r, const Vec3& p, const Vec3& lo,
                    const Vec3& hi) const {
    if (!v.any_in(v.anchor_sums, lo, hi)) return false;
    int a[3], b[3];
    v.range(lo, hi, a, b);
    // The anchors of each x slice of the box: a run of the ascending list, from one search.
    for (int x = a[0]; x < b[0]; ++x) {
      auto it = std::lower_bound(v.anchor_list.begin(), v.anchor_list.end(), v.at(x, a[1], 0));
      for (size_t end = v.at(x, b[1] - 1, v.nz); it != v.anchor_list.end() && *it < end; ++it) {
        int y = static_cast<int>(*it / v.nz % v.ny), z = static_cast<int>(*it % v.nz);
        if (y < a[1] || y >= b[1] || z < a[2] || z >= b[2]) continue;
        if (inside(bodies_[g], r.transpose() * (v.centre(x, y, z) - p))) return true;
      }
    }
    return false;
  }


  // The first triangle of a mesh body (posed by r, p) within ``margin`` of an obstacle voxel
  // (each voxel grown by the margin along every axis), -1 for none: down the body's triangle
  // tree, a node kept while its box, posed, has voxels near it (the summed-volume table),
  // then each leaf triangle against the voxels its box covers. Several times cheaper than
  // coal's mesh against the voxels' surface, and the same answer where the body's surface
  // meets the voxels (a body wholly inside them meets them too: the anchor lookup before
  // it is a shortcut; voxels wholly inside the body are `holds_voxels`').
  int triangles_touch(const TriangleTree& tree, const Voxels& v, const Mat3& r, const Vec3& p,
                      double margin) const {
    int hit = -1;
    tree.any_leaf(
        [&](const Vec3& lo, const Vec3& hi) { return node_near(v, r, p, lo, hi, margin); },
        [&](int first, int count) {
          for (int i = first; i < first + count; ++i)
            if (triangle_touches(tree, i, v, r, p, margin)) {
              hit = i;
              return true;
            }
          return false;
        });
    return hit;
  }

  // Whether a node of a body's triangle tree (its box [lo, hi] in the body's frame, posed by
  // r, p) may hold a triangle within ``margin`` of an obstacle voxel along every axis: its
  // bounding ball not clear of them by √3 times the margin (a grown voxel's corners) by
  // the distance bounds, and voxels near its box by the summed volumes.
  bool node_near(const Voxels& v, const Mat3& r, const Vec3& p, const Vec3& lo, const Vec3& hi,
                 double margin) const {
    Vec3 c = posed(r, p, (lo + hi) / 2), half = (hi - lo) / 2;
    if (v.near.ball_clear(c, half.norm(), std::sqrt(3.0) * margin + kPad)) return false;
    Vec3 e = r.cwiseAbs() * half + Vec3::Constant(margin + kPad);
    return v.any_within(c - e, c + e);
  }

  // Whether triangle i of the tree (posed by r, p) lies within ``margin`` of an obstacle
  // voxel (each voxel grown by the margin along every axis), as triangles_touch tests
  // each: every obstacle voxel its box covers, the triangle prepared for the overlap tests
  // (TriangleBox) only where there is one (mostly there is none).
  bool triangle_touches(const TriangleTree& tree, int i, const Voxels& v, const Mat3& r,
                        const Vec3& p, double margin) const {
    const auto& t = tree.triangles[i];
    Vec3 a = posed(r, p, tree.vertices[t[0]]), b = posed(r, p, tree.vertices[t[1]]),
         c = posed(r, p, tree.vertices[t[2]]);
    Vec3 pad = Vec3::Constant(margin + kPad);
    double h = v.size / 2 + margin;
    int lo[3], hi[3];
    if (!v.range(a.cwiseMin(b).cwiseMin(c) - pad, a.cwiseMax(b).cwiseMax(c) + pad, lo, hi))
      return false;
    std::optional<TriangleBox> box;
    return v.any_voxel(lo, hi, [&](int x, int y, int z) {
      if (!box) box.emplace(a, b, c);
      return box->overlaps(v.centre(x, y, z), h);
    });
  }

  // ----------------------------------------------------------------- the certificate

  State state(const double* q) {
    State s;
    state(q, s);
    return s;
  }

  // The state at q into s (its buffers reused).
  void state(const double* q, State& s) {
    pose(q);
    s.refined_pairs.clear();
    s.rot.assign(rot_.begin(), rot_.begin() + n_robot_);
    s.pos.assign(pos_.begin(), pos_.begin() + n_robot_);
    s.lo.assign(lo_.begin(), lo_.begin() + n_robot_);
    s.hi.assign(hi_.begin(), hi_.begin() + n_robot_);
    size_t p = pairs_.size();
    s.lower.assign(p + vpairs_.size(), -1.0);
    s.refined.assign(p + vpairs_.size(), 0);
    s.sphered.assign(p + vpairs_.size(), 0);
    for (size_t k = 0; k < vpairs_.size(); ++k) {  // no voxel within `clear` of the box
      auto [g, f] = vpairs_[k];
      const Voxels& v = voxels_[f];
      Vec3 pad = Vec3::Constant(v.clear);
      double near = v.any_within(lo_[g] - pad, hi_[g] + pad) ? 0.0 : v.clear;
      s.lower[p + k] = std::max(near, v.bound(centre_[g]) - bodies_[g].half.norm());
    }
    // Per body and coordinate, the farthest any point of the body is from the joint's axis
    // (its box's centre off the axis, plus the box's half diagonal): what a point's speed
    // per unit of that joint's speed is at s, before the joints beyond it move the body.
    s.spans.resize(static_cast<size_t>(n_robot_) * nq_);
    for (int g = 0; g < n_robot_; ++g) {
      Vec3 centre = (lo_[g] + hi_[g]) / 2;
      double extent = bodies_[g].half.norm();
      for (int i = 0; i < nq_; ++i) {
        if (!revolute_[i]) {
          s.spans[g * nq_ + i] = std::numeric_limits<double>::infinity();
          continue;
        }
        int j = q_joint_[i];
        Vec3 axis = (joint_rot_[j] * joints_[j].axis).normalized(), off = centre - joint_pos_[j];
        s.spans[g * nq_ + i] = (off - off.dot(axis) * axis).norm() + extent;
      }
    }
  }

  // Body i's pose and world-aligned box at state s (an environment body's are fixed).
  const Mat3& rot_at(const State& s, int i) const { return i < n_robot_ ? s.rot[i] : rot_[i]; }
  const Vec3& pos_at(const State& s, int i) const { return i < n_robot_ ? s.pos[i] : pos_[i]; }
  const Vec3& lo_at(const State& s, int i) const { return i < n_robot_ ? s.lo[i] : lo_[i]; }
  const Vec3& hi_at(const State& s, int i) const { return i < n_robot_ ? s.hi[i] : hi_[i]; }

  // Pair k's lower bound at s: its world-aligned box gap (a lower bound of the distance:
  // every point of a body is inside its box) until refined.
  double& lower(State& s, size_t k) const {
    double& l = s.lower[k];
    if (l < 0 && k < pairs_.size()) {
      auto [a, b] = pairs_[k];
      Vec3 gap = (lo_at(s, a) - hi_at(s, b)).cwiseMax(lo_at(s, b) - hi_at(s, a)).cwiseMax(0.0);
      l = gap.norm();
    }
    return l;
  }

  // robots.certify.body_motion: how far any point of each robot body moves along a -> b,
  // then a last slot of 0 for the environment (into moves_).
  const std::vector<double>& body_motion(const State& sa, const State& sb,
                                         const std::vector<double>& a,
                                         const std::vector<double>& b) {
    dq_.resize(nq_);
    moves_.assign(n_robot_ + 1, 0.0);
    for (int i = 0; i < nq_; ++i) dq_[i] = std::abs(b[i] - a[i]);
    for (int g = 0; g < n_robot_; ++g) {
      const double* r = reach_.data() + g * nq_;
      double beyond = 0;  // Σ over later coordinates of reach·|Δq|
      for (int i = nq_ - 1; i >= 0; --i) {
        double span = std::min(sa.spans[g * nq_ + i], sb.spans[g * nq_ + i]);
        moves_[g] += std::min(r[i], span + beyond) * dq_[i];
        beyond += r[i] * dq_[i];
      }
    }
    return moves_;
  }

  double distance(const std::vector<coal::ComputeDistance>& which, const State& s, int k) {
    auto [a, b] = pairs_[k];
    distance_result_.clear();
    coal::Transform3s ta(rot_at(s, a), pos_at(s, a)), tb(rot_at(s, b), pos_at(s, b));
    return which[k](ta, tb, distance_request_, distance_result_);
  }

  // Body to voxel surface (its distance to the voxels while it is outside them).
  double voxel_distance(std::vector<coal::ComputeDistance>& which, const State& s, size_t k) {
    int g = vpairs_[k].first;
    distance_result_.clear();
    coal::Transform3s tb(s.rot[g], s.pos[g]);
    return which[k](tb, coal::Transform3s::Identity(), distance_request_, distance_result_);
  }

  // CollisionWorld.pair_bound: the hulls' distance where exact or large enough, else exact;
  // ``exact``: whether it is the distance itself. The hulls' distance is the bodies' own too
  // where its nearest points lie on the bodies' surfaces (a mesh's hull touching it there):
  // the bodies are no farther apart than those points, nor nearer than their hulls. On the
  // UR5's links that holds for three of four the hulls fall short at, each saving a mesh
  // distance that costs some twenty hull distances.
  double pair_bound(const State& s, int k, double need, bool& exact) {
    size_t p = pairs_.size();
    if (static_cast<size_t>(k) >= p) {
      int g = vpairs_[k - p].first;
      double d = voxel_distance(vhull_distances_, s, k - p);
      exact = bodies_[g].hull_exact;
      if (d >= need || exact) return d;
      exact = true;
      if (d > 0 && on_surface(s, g, distance_result_.nearest_points[0])) return d;
      return voxel_distance(vdistances_, s, k - p);
    }
    double d = distance(hull_distances_, s, k);
    auto [a, b] = pairs_[k];
    exact = bodies_[a].hull_exact && bodies_[b].hull_exact;
    if (d >= need || exact) return d;
    exact = true;
    if (d > 0 && on_surface(s, a, distance_result_.nearest_points[0]) &&
        on_surface(s, b, distance_result_.nearest_points[1]))
      return d;
    return distance(distances_, s, k);
  }

  // Whether the world point p lies on body i's surface at state s: on the shape itself where
  // its hull is exact, else within kOnSurface of one of its mesh's triangles (the body's
  // triangle tree; a mesh without one: never).
  bool on_surface(const State& s, int i, const Vec3& p) const {
    const Body& body = bodies_[i];
    if (body.hull_exact) return true;
    const TriangleTree& t = body.tree;
    if (t.empty()) return false;
    Vec3 x = rot_at(s, i).transpose() * (p - pos_at(s, i));
    return t.any_leaf(
        [&](const Vec3& lo, const Vec3& hi) {
          return (x.array() >= lo.array() - kOnSurface).all() &&
                 (x.array() <= hi.array() + kOnSurface).all();
        },
        [&](int first, int count) {
          for (int j = first; j < first + count; ++j) {
            const auto& tri = t.triangles[j];
            Vec3 c = closest_on_triangle(x, t.vertices[tri[0]], t.vertices[tri[1]],
                                         t.vertices[tri[2]]);
            if ((c - x).squaredNorm() <= kOnSurface * kOnSurface) return true;
          }
          return false;
        });
  }

  // m: a point this near a mesh's triangle is on its surface (on_surface). GJK's nearest
  // points sit on the hull within round-off; a point off the mesh is off by far more.
  static constexpr double kOnSurface = 1e-6;

  // The point of triangle abc nearest to p (Ericson, Real-Time Collision Detection, 5.1.5).
  static Vec3 closest_on_triangle(const Vec3& p, const Vec3& a, const Vec3& b, const Vec3& c) {
    Vec3 ab = b - a, ac = c - a, ap = p - a;
    double d1 = ab.dot(ap), d2 = ac.dot(ap);
    if (d1 <= 0 && d2 <= 0) return a;
    Vec3 bp = p - b;
    double d3 = ab.dot(bp), d4 = ac.dot(bp);
    if (d3 >= 0 && d4 <= d3) return b;
    double vc = d1 * d4 - d3 * d2;
    if (vc <= 0 && d1 >= 0 && d3 <= 0) return a + d1 / (d1 - d3) * ab;
    Vec3 cp = p - c;
    double d5 = ab.dot(cp), d6 = ac.dot(cp);
    if (d6 >= 0 && d5 <= d6) return c;
    double vb = d5 * d2 - d1 * d6;
    if (vb <= 0 && d2 >= 0 && d6 <= 0) return a + d2 / (d2 - d6) * ac;
    double va = d3 * d6 - d5 * d4;
    if (va <= 0 && d4 - d3 >= 0 && d5 - d6 >= 0)
      return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b);
    double denom = 1 / (va + vb + vc);
    return a + ab * (vb * denom) + ac * (vc * denom);
  }

  // A lower bound on distance pair k at state s from a body's spheres, where that is cheap:
  // a robot body against the voxels (each sphere's distance bound) or against a body
  // without spheres (ball_gap); 0 otherwise (two bodies with spheres: coal's hulls are
  // cheaper than every sphere against every other).
  double sphere_bound(const State& s, size_t k) const {
    size_t p = pairs_.size();
    int a = k < p ? pairs_[k].first : vpairs_[k - p].first;
    int b = k < p ? pairs_[k].second : -1;
    const Body& body = bodies_[a];
    if (body.spheres.empty() || (b >= 0 && !bodies_[b].spheres.empty())) return 0;
    double best = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < body.sphere_centres.size(); ++i) {
      Vec3 c = pos_at(s, a) + rot_at(s, a) * body.sphere_centres[i];
      double r = body.sphere_radii[i];
      best = std::min(best, b < 0 ? voxels_[vpairs_[k - p].second].bound(c) - r
                                  : ball_gap(bodies_[b],
                                             rot_at(s, b).transpose() * (c - pos_at(s, b)), r));
    }
    return std::max(best, 0.0);
  }

  // robots.certify._segment: pairs short of clearance refined at both ends, closest first;
  // clear by the state check's margin everywhere, as robots.certify demands. A pair is short
  // when its bounds at the two ends sum to no more than its need (the bodies' motions, the
  // slack and twice the margin). An environment pair is looked at only where the robot
  // body's tree finds the environment body's box within half the body's largest need of
  // the union of its boxes at the ends: any other is not short, as a box farther than that
  // along an axis has a box gap beyond half that need at each end, and the bounds are at
  // least the box gaps (the half grown by 1e-9 of itself against the rounding of the gaps'
  // norms and sums).
  Verdict segment(State& sa, State& sb, const std::vector<double>& a,
                  const std::vector<double>& b) {
    const std::vector<double>& moves = body_motion(sa, sb, a, b);
    auto& short_pairs = short_pairs_;
    short_pairs.clear();
    size_t p = pairs_.size();
    auto consider = [&](size_t k) {
      double need = (k < p ? moves[slot_[k].first] + moves[slot_[k].second]
                           : moves[vpairs_[k - p].first]) +
                    slack_ + 2 * margin_;
      double total = lower(sa, k) + lower(sb, k);
      if (total <= need) short_pairs.emplace_back(total, static_cast<int>(k), need);
    };
    for (int k : robot_pairs_) consider(k);
    for (size_t k = 0; k < vpairs_.size(); ++k) consider(p + k);
    double still = moves[n_robot_];  // the largest motion of an environment body
    for (int g = 0; g < n_robot_; ++g)
      if (bodies_[g].joint < 0) still = std::max(still, moves[g]);
    for (int g = 0; g < n_robot_; ++g) {
      double reach = (moves[g] + still + slack_ + 2 * margin_) / 2 * (1 + 1e-9);
      cert_near_.clear();
      env_trees_[g].near(sa.lo[g].cwiseMin(sb.lo[g]), sa.hi[g].cwiseMax(sb.hi[g]), reach,
                         cert_near_);
      for (int k : cert_near_) consider(k);
    }
    std::sort(short_pairs.begin(), short_pairs.end());
    for (auto [total, k, need] : short_pairs) {
      if (use_spheres) {
        for (State* s : {&sa, &sb}) {
          if (s->sphered[k]) continue;
          s->lower[k] = std::max(s->lower[k], sphere_bound(*s, k));
          s->sphered[k] = 1;
        }
        if (sa.lower[k] + sb.lower[k] > need) continue;
      }
      for (State* s : {&sa, &sb}) {
        if (s->refined[k] == kExact) continue;
        // The hulls' distance is enough where it makes up the need with the other end's
        // bound; an end whose hulls were enough for a longer segment is measured exactly.
        double other = (s == &sa ? sb : sa).lower[k];
        double want = s->refined[k] == kHull ? std::numeric_limits<double>::infinity()
                                             : std::max(need - other, 2 * margin_);
        bool exact;
        s->lower[k] = std::max(s->lower[k], pair_bound(*s, k, want, exact));
        if (!s->refined[k]) s->refined_pairs.push_back(k);
        s->refined[k] = exact ? kExact : kHull;
        if (exact && s->lower[k] <= margin_) return Verdict::kContact;
      }
      if (sa.lower[k] + sb.lower[k] <= need) return Verdict::kSplit;
    }
    return Verdict::kFree;
  }

  // A pair neither of whose bodies moves along a -> b (``moves``: body_motion's) is at the
  // midpoint where it is at the ends: the midpoint takes an end's refined bound instead of
  // computing it again (a wrist turning beside the voxels of its own shadow had every still
  // link's distance to them computed again at every midpoint).
  void inherit(State& sm, const State& sa, const State& sb, const std::vector<double>& moves) {
    size_t p = pairs_.size();
    for (const State* end : {&sa, &sb})
      for (int k : end->refined_pairs) {
        double moved = static_cast<size_t>(k) < p ? moves[slot_[k].first] + moves[slot_[k].second]
                                                  : moves[vpairs_[k - p].first];
        if (moved != 0.0) continue;
        double& l = lower(sm, k);
        if (sa.refined[k]) l = std::max(l, sa.lower[k]);
        if (sb.refined[k]) l = std::max(l, sb.lower[k]);
        if (!sm.refined[k]) sm.refined_pairs.push_back(k);
        sm.refined[k] = std::max(sa.refined[k], sb.refined[k]);
      }
  }

  // ``depth``: the bisection's, whose midpoint (its configuration and state) is
  // midpoints_[depth], kept from call to call so that no bisection allocates anew.
  bool certify_segment(State& sa, State& sb, const std::vector<double>& a,
                       const std::vector<double>& b, size_t depth = 0) {
    Verdict v = segment(sa, sb, a, b);
    if (v != Verdict::kSplit) return v == Verdict::kFree;
    if (midpoints_.size() <= depth) midpoints_.push_back(std::make_unique<Midpoint>());
    Midpoint& mid = *midpoints_[depth];
    std::vector<double>& m = mid.q;
    m.resize(nq_);
    double longest = 0;
    for (int i = 0; i < nq_; ++i) {
      longest = std::max(longest, std::abs(b[i] - a[i]));
      m[i] = (a[i] + b[i]) / 2;
    }
    if (longest < min_step_) return false;
    State& sm = mid.state;
    state(m.data(), sm);
    inherit(sm, sa, sb, moves_);  // segment's body_motion of a -> b
    return certify_segment(sa, sm, a, m, depth + 1) && certify_segment(sm, sb, m, b, depth + 1);
  }
};

}  // namespace

// `TriangleTree::inside` for many points, for robots.statecheck.inside_mesh.
py::array_t<bool> inside_mesh(const Array<double>& vertices, const Array<int>& faces,
                              const Array<double>& points) {
  require(points.ndim() == 2 && points.shape(1) == 3, "points must be (P, 3)");
  TriangleTree tree = triangle_tree(vertices, faces);
  auto p = points.unchecked<2>();
  py::array_t<bool> out(p.shape(0));
  auto o = out.mutable_unchecked<1>();
  for (py::ssize_t i = 0; i < p.shape(0); ++i) o(i) = tree.inside(Vec3(p(i, 0), p(i, 1), p(i, 2)));
  return out;
}

PYBIND11_MODULE(_statecheck, m) {
  m.doc() = "Collision checks and segment certificates of robot configurations (coal).";
  m.def("inside_mesh", &inside_mesh, py::arg("vertices"), py::arg("faces"), py::arg("points"));
  py::class_<Checker>(m, "Checker")
      .def(py::init<int, double>(), py::arg("nq"), py::arg("margin"))
      .def("add_joint", &Checker::add_joint, py::arg("parent"), py::arg("idx_q"),
           py::arg("revolute"), py::arg("rot"), py::arg("trans"), py::arg("axis"))
      .def("add_body", &Checker::add_body, py::arg("joint"), py::arg("rot"), py::arg("trans"),
           py::arg("center"), py::arg("half"), py::arg("kind"), py::arg("params"),
           py::arg("vertices"), py::arg("faces"), py::arg("hull_vertices"), py::arg("hull_faces"),
           py::arg("hull_exact"))
      .def("set_spheres", &Checker::set_spheres, py::arg("body"), py::arg("spheres"),
           py::arg("inside"))
      .def_readwrite("use_spheres", &Checker::use_spheres)
      .def_readwrite("use_cells", &Checker::use_cells)
      .def_property_readonly("cell_count", &Checker::cell_count)
      .def("set_pairs", &Checker::set_pairs, py::arg("pairs"))
      .def("add_voxels", &Checker::add_voxels, py::arg("mask"), py::arg("origin"),
           py::arg("size"), py::arg("vertices"), py::arg("faces"), py::arg("anchors"),
           py::arg("distances"), py::arg("clear"))
      .def("valid", &Checker::valid, py::arg("q"))
      .def("valid_mask", &Checker::valid_mask, py::arg("qs"))
      .def("path_free", &Checker::path_free, py::arg("path"), py::arg("resolution"),
           py::arg("coarse"))
      .def("set_certificate", &Checker::set_certificate, py::arg("reach"), py::arg("revolute"),
           py::arg("q_joint"), py::arg("slack"), py::arg("min_step"))
      .def("certify", &Checker::certify, py::arg("a"), py::arg("b"))
      .def("clearances", &Checker::clearances, py::arg("qs"), py::arg("skip"))
      .def("pair_hits", &Checker::pair_hits, py::arg("qs"))
      .def("plan", &Checker::plan, py::arg("start"), py::arg("goal"), py::arg("low"),
           py::arg("high"), py::arg("range"), py::arg("resolution"), py::arg("coarse"),
           py::arg("seed"), py::arg("checks"), py::arg("time_limit"), py::arg("simplify_time"),
           py::arg("tries"))
      .def_property_readonly("n_bodies", &Checker::n_bodies);
}
