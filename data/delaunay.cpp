#include "data/delaunay.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>

namespace roadfuse::data {

namespace {

// > 0 when c is to the left of a->b (counter-clockwise a, b, c).
inline double cross(double ax, double ay, double bx, double by, double cx, double cy) {
  return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
}

// > 0 when d lies inside the circumcircle of the counter-clockwise triangle a, b, c.
inline double in_circle(double ax, double ay, double bx, double by, double cx, double cy,
                        double dx, double dy) {
  const double adx = ax - dx, ady = ay - dy, bdx = bx - dx, bdy = by - dy, cdx = cx - dx,
               cdy = cy - dy;
  const double alift = adx * adx + ady * ady, blift = bdx * bdx + bdy * bdy,
               clift = cdx * cdx + cdy * cdy;
  return adx * (bdy * clift - cdy * blift) - ady * (bdx * clift - cdx * blift) +
         alift * (bdx * cdy - bdy * cdx);
}

inline double circumradius_squared(double ax, double ay, double bx, double by, double cx,
                                   double cy) {
  const double dx = bx - ax, dy = by - ay, ex = cx - ax, ey = cy - ay;
  const double bl = dx * dx + dy * dy, cl = ex * ex + ey * ey, d = 0.5 / (dx * ey - dy * ex);
  const double x = (ey * bl - dy * cl) * d, y = (dx * cl - ex * bl) * d;
  return x * x + y * y;
}

inline int next_halfedge(int e) { return e % 3 == 2 ? e - 2 : e + 1; }
inline int prev_halfedge(int e) { return e % 3 == 0 ? e + 2 : e - 1; }

class SweepTriangulator {
 public:
  SweepTriangulator(const std::vector<double>& x, const std::vector<double>& y) : x_(x), y_(y) {}

  Triangulation run() {
    const int n = static_cast<int>(x_.size());
    Triangulation result;
    if (n < 3) return result;
    int i0, i1, i2;
    if (!choose_seed(i0, i1, i2)) return result;
    double ccx, ccy;
    circumcentre(i0, i1, i2, ccx, ccy);
    centre_x_ = ccx;
    centre_y_ = ccy;

    std::vector<double> distance(n);
    for (int i = 0; i < n; ++i)
      distance[i] = (x_[i] - ccx) * (x_[i] - ccx) + (y_[i] - ccy) * (y_[i] - ccy);
    std::vector<int> order(n);
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) {
      return distance[a] < distance[b] || (distance[a] == distance[b] && a < b);
    });

    hull_next_.assign(n, -1);
    hull_prev_.assign(n, -1);
    hull_tri_.assign(n, -1);
    on_hull_.assign(n, 0);
    hash_size_ = std::max(1, static_cast<int>(std::ceil(std::sqrt(double(n)))));
    hull_hash_.assign(hash_size_, -1);
    triangles_.reserve(6 * n);
    halfedges_.reserve(6 * n);

    hull_next_[i0] = i1, hull_next_[i1] = i2, hull_next_[i2] = i0;
    hull_prev_[i0] = i2, hull_prev_[i1] = i0, hull_prev_[i2] = i1;
    on_hull_[i0] = on_hull_[i1] = on_hull_[i2] = 1;
    const int t0 = add_triangle(i0, i1, i2, -1, -1, -1);
    hull_tri_[i0] = t0, hull_tri_[i1] = t0 + 1, hull_tri_[i2] = t0 + 2;
    hash_insert(i0), hash_insert(i1), hash_insert(i2);

    double last_x = std::numeric_limits<double>::quiet_NaN(), last_y = last_x;
    for (const int p : order) {
      if (p == i0 || p == i1 || p == i2) continue;
      const double px = x_[p], py = y_[p];
      if (std::abs(px - last_x) <= 1e-12 && std::abs(py - last_y) <= 1e-12) continue;
      last_x = px, last_y = py;
      insert_point(p);
    }
    result.triangles = std::move(triangles_);
    result.halfedges = std::move(halfedges_);
    return result;
  }

 private:
  bool choose_seed(int& i0, int& i1, int& i2) const {
    const int n = static_cast<int>(x_.size());
    double min_x = x_[0], max_x = x_[0], min_y = y_[0], max_y = y_[0];
    for (int i = 1; i < n; ++i) {
      min_x = std::min(min_x, x_[i]), max_x = std::max(max_x, x_[i]);
      min_y = std::min(min_y, y_[i]), max_y = std::max(max_y, y_[i]);
    }
    const double cx = 0.5 * (min_x + max_x), cy = 0.5 * (min_y + max_y);
    auto squared = [&](int i, double ax, double ay) {
      return (x_[i] - ax) * (x_[i] - ax) + (y_[i] - ay) * (y_[i] - ay);
    };
    i0 = 0;
    for (int i = 1; i < n; ++i)
      if (squared(i, cx, cy) < squared(i0, cx, cy)) i0 = i;
    i1 = -1;
    for (int i = 0; i < n; ++i) {
      const double d = squared(i, x_[i0], y_[i0]);
      if (d > 0 && (i1 < 0 || d < squared(i1, x_[i0], y_[i0]))) i1 = i;
    }
    if (i1 < 0) return false;
    i2 = -1;
    double best = std::numeric_limits<double>::infinity();
    for (int i = 0; i < n; ++i) {
      if (i == i0 || i == i1) continue;
      if (std::abs(cross(x_[i0], y_[i0], x_[i1], y_[i1], x_[i], y_[i])) < 1e-12) continue;
      const double r = circumradius_squared(x_[i0], y_[i0], x_[i1], y_[i1], x_[i], y_[i]);
      if (r < best) best = r, i2 = i;
    }
    if (i2 < 0) return false;
    if (cross(x_[i0], y_[i0], x_[i1], y_[i1], x_[i2], y_[i2]) < 0) std::swap(i1, i2);
    return true;
  }

  void circumcentre(int a, int b, int c, double& cx, double& cy) const {
    const double dx = x_[b] - x_[a], dy = y_[b] - y_[a], ex = x_[c] - x_[a], ey = y_[c] - y_[a];
    const double bl = dx * dx + dy * dy, cl = ex * ex + ey * ey, d = 0.5 / (dx * ey - dy * ex);
    cx = x_[a] + (ey * bl - dy * cl) * d;
    cy = y_[a] + (dx * cl - ex * bl) * d;
  }

  int hash_key(int p) const {
    const double angle = std::atan2(y_[p] - centre_y_, x_[p] - centre_x_);  // [-pi, pi]
    int key = static_cast<int>(std::floor((angle + M_PI) / (2 * M_PI) * hash_size_));
    return ((key % hash_size_) + hash_size_) % hash_size_;
  }
  void hash_insert(int p) { hull_hash_[hash_key(p)] = p; }

  bool visible(int a, int p) const {  // p is strictly outside hull edge a -> hull_next(a)
    const int b = hull_next_[a];
    return cross(x_[a], y_[a], x_[b], y_[b], x_[p], y_[p]) < 0;
  }

  void insert_point(int p) {
    // A hull vertex near p's direction from the centre, then walk to an edge p can see.
    const int key = hash_key(p);
    int start = -1;
    for (int j = 0; j < hash_size_; ++j) {
      const int candidate = hull_hash_[(key + j) % hash_size_];
      if (candidate >= 0 && on_hull_[candidate]) {
        start = candidate;
        break;
      }
    }
    if (start < 0) return;
    start = hull_prev_[start];
    int e = start;
    while (!visible(e, p)) {
      e = hull_next_[e];
      if (e == start) return;  // on or inside the hull: a numerical duplicate
    }
    int n = hull_next_[e];
    const int t = add_triangle(e, p, n, -1, -1, hull_tri_[e]);
    hull_tri_[e] = t;
    hull_tri_[p] = t + 1;
    legalize(t + 2);

    while (visible(n, p)) {  // walk forward (counter-clockwise) over the edges p also sees
      const int nn = hull_next_[n];
      const int s = add_triangle(n, p, nn, hull_tri_[p], -1, hull_tri_[n]);
      hull_tri_[p] = s + 1;
      legalize(s + 2);
      on_hull_[n] = 0;
      n = nn;
    }
    while (true) {  // and backward
      const int q = hull_prev_[e];
      if (!visible(q, p)) break;
      const int s = add_triangle(q, p, e, -1, hull_tri_[e], hull_tri_[q]);
      hull_tri_[q] = s;
      legalize(s + 2);
      on_hull_[e] = 0;
      e = q;
    }
    hull_next_[e] = p, hull_prev_[p] = e;
    hull_next_[p] = n, hull_prev_[n] = p;
    on_hull_[p] = 1;
    hash_insert(p);
    hash_insert(e);
  }

  int add_triangle(int a, int b, int c, int twin_ab, int twin_bc, int twin_ca) {
    const int t = static_cast<int>(triangles_.size());
    triangles_.push_back(a), triangles_.push_back(b), triangles_.push_back(c);
    halfedges_.push_back(-1), halfedges_.push_back(-1), halfedges_.push_back(-1);
    link(t, twin_ab), link(t + 1, twin_bc), link(t + 2, twin_ca);
    return t;
  }

  void link(int a, int b) {
    halfedges_[a] = b;
    if (b >= 0) halfedges_[b] = a;
  }

  // Restores the Delaunay condition around half-edge `a` (opposite the newly added point)
  // by flipping edges, following each flip to the two edges it exposes.
  void legalize(int first) {
    stack_.clear();
    stack_.push_back(first);
    while (!stack_.empty()) {
      const int a = stack_.back();
      stack_.pop_back();
      const int b = halfedges_[a];
      if (b < 0) continue;
      const int al = next_halfedge(a), ar = prev_halfedge(a);
      const int br = next_halfedge(b), bl = prev_halfedge(b);
      const int p0 = triangles_[ar], pr = triangles_[a], pl = triangles_[al], p1 = triangles_[bl];
      if (!(in_circle(x_[p0], y_[p0], x_[pr], y_[pr], x_[pl], y_[pl], x_[p1], y_[p1]) > 0)) continue;
      // Flip pr-pl to p0-p1: triangle a becomes (p0, p1, pl), triangle b becomes (p0, pr, p1).
      triangles_[a] = p1;
      triangles_[b] = p0;
      const int twin_bl = halfedges_[bl], twin_ar = halfedges_[ar];
      link(a, twin_bl);
      link(b, twin_ar);
      link(ar, bl);
      if (twin_bl < 0) hull_tri_[p1] = a;  // hull edge p1->pl moved from bl to a
      if (twin_ar < 0) hull_tri_[p0] = b;  // hull edge p0->pr moved from ar to b
      stack_.push_back(a);
      stack_.push_back(br);
    }
  }

  const std::vector<double>& x_;
  const std::vector<double>& y_;
  double centre_x_ = 0, centre_y_ = 0;
  int hash_size_ = 1;
  std::vector<int> hull_next_, hull_prev_, hull_tri_, hull_hash_, stack_;
  std::vector<uint8_t> on_hull_;
  std::vector<int> triangles_, halfedges_;
};

}  // namespace

Triangulation delaunay_triangulate(const std::vector<double>& x, const std::vector<double>& y) {
  if (x.size() != y.size())
    throw std::runtime_error("delaunay_triangulate: x has " + std::to_string(x.size()) +
                             " values but y has " + std::to_string(y.size()));
  return SweepTriangulator(x, y).run();
}

}  // namespace roadfuse::data
