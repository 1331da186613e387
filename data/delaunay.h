#pragma once
// 2-D Delaunay triangulation by a radial sweep (points are added in order of distance from a
// seed circumcentre, each one outside the current hull; edges are legalised by flips).
// O(n log n): about 2 ms for the ~19k projected points of a KITTI frame, where cv::Subdiv2D
// takes ~100 ms. cv::Subdiv2D stays the oracle in the tests.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace roadfuse::data {

struct Triangulation {
  // 3 point indices per triangle, counter-clockwise in (x, y) (cross product > 0).
  std::vector<int> triangles;
  // halfedges[e] is the opposite half-edge of half-edge e (from triangles[e] to the next
  // vertex of its triangle), or -1 on the convex hull.
  std::vector<int> halfedges;
  size_t triangle_count() const { return triangles.size() / 3; }
};

// Exact duplicates and points that coincide numerically are skipped (they get no triangle).
// Fewer than 3 points, or all collinear: no triangles.
Triangulation delaunay_triangulate(const std::vector<double>& x, const std::vector<double>& y);

}  // namespace roadfuse::data
