// CGAL checks on a triangle soup that may be non-manifold (shared interfaces of a
// multi-region complex): degenerate triangles and pairwise intersections other than
// the shared vertices and edges, with exact predicates.
#include "cgal/bridge.h"

#include <CGAL/Box_intersection_d/Box_with_info_d.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/box_intersection_d.h>
#include <CGAL/intersections.h>

#include <array>
#include <vector>

#include "common/guard.h"
#include "tomomesh/src/surface/cgal/ffi.rs.h"

namespace tomomesh {
namespace {

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Triangle = Kernel::Triangle_3;
using Segment = Kernel::Segment_3;
using Box = CGAL::Box_intersection_d::Box_with_info_d<double, 3, std::size_t>;

// Whether two triangles meet anywhere other than the vertices they share by index.
bool improperly_intersect(const std::vector<Point> &pts, const std::array<uint32_t, 3> &a,
                          const std::array<uint32_t, 3> &b) {
  int shared = 0;
  int ia = -1, ib = -1;  // positions of one shared vertex
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      if (a[i] == b[j]) {
        ++shared;
        ia = i;
        ib = j;
      }
  if (shared == 3) return true;  // duplicated face
  const Triangle ta(pts[a[0]], pts[a[1]], pts[a[2]]);
  const Triangle tb(pts[b[0]], pts[b[1]], pts[b[2]]);
  if (shared == 0) return CGAL::do_intersect(ta, tb);
  if (shared == 2) {
    // Sharing an edge, they overlap only if coplanar with both apexes on one side.
    uint32_t apex_a = 0, apex_b = 0;
    for (int i = 0; i < 3; ++i) {
      if (a[i] != b[0] && a[i] != b[1] && a[i] != b[2]) apex_a = a[i];
      if (b[i] != a[0] && b[i] != a[1] && b[i] != a[2]) apex_b = b[i];
    }
    uint32_t e0 = 0, e1 = 0;
    int k = 0;
    for (int i = 0; i < 3; ++i)
      if (a[i] != apex_a) (k++ == 0 ? e0 : e1) = a[i];
    if (CGAL::orientation(pts[e0], pts[e1], pts[apex_a], pts[apex_b]) != CGAL::COPLANAR)
      return false;
    return CGAL::coplanar_orientation(pts[e0], pts[e1], pts[apex_a], pts[apex_b]) ==
           CGAL::POSITIVE;
  }
  // One shared vertex: if the other two vertices of one triangle lie strictly on
  // one side of the other's plane, they meet only there (the common case, decided
  // by two orientation predicates).
  const auto one_side = [&](const std::array<uint32_t, 3> &t, const std::array<uint32_t, 3> &u,
                            int iu) {
    const auto s1 = CGAL::orientation(pts[t[0]], pts[t[1]], pts[t[2]], pts[u[(iu + 1) % 3]]);
    const auto s2 = CGAL::orientation(pts[t[0]], pts[t[1]], pts[t[2]], pts[u[(iu + 2) % 3]]);
    return s1 != CGAL::COPLANAR && s1 == s2;
  };
  if (one_side(a, b, ib) || one_side(b, a, ia)) return false;
  // Otherwise they meet elsewhere iff an opposite edge meets the other triangle.
  const Segment opp_a(pts[a[(ia + 1) % 3]], pts[a[(ia + 2) % 3]]);
  const Segment opp_b(pts[b[(ib + 1) % 3]], pts[b[(ib + 2) % 3]]);
  return CGAL::do_intersect(opp_a, tb) || CGAL::do_intersect(opp_b, ta);
}

}  // namespace

SoupCheck cgal_check_triangle_soup(rust::Slice<const double> points,
                                   rust::Slice<const uint32_t> triangles,
                                   uint64_t max_reported) {
  return guarded(
      "CGAL self-intersection check",
      [&]() {
        const std::size_t np = points.size() / 3;
        const std::size_t nt = triangles.size() / 3;
        std::vector<Point> pts;
        pts.reserve(np);
        for (std::size_t i = 0; i < np; ++i)
          pts.emplace_back(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
        std::vector<std::array<uint32_t, 3>> tris(nt);
        for (std::size_t t = 0; t < nt; ++t) {
          for (int k = 0; k < 3; ++k) {
            const uint32_t v = triangles[3 * t + k];
            if (v >= np) throw std::runtime_error("triangle vertex index out of range");
            tris[t][k] = v;
          }
        }

        SoupCheck result;
        result.intersecting_count = 0;
        std::vector<Box> boxes;
        boxes.reserve(nt);
        for (std::size_t t = 0; t < nt; ++t) {
          const auto &f = tris[t];
          if (CGAL::collinear(pts[f[0]], pts[f[1]], pts[f[2]])) {
            result.degenerate.push_back(static_cast<uint32_t>(t));
            continue;  // a degenerate triangle has no well-defined intersections
          }
          boxes.emplace_back(pts[f[0]].bbox() + pts[f[1]].bbox() + pts[f[2]].bbox(), t);
        }
        auto report = [&](const Box &x, const Box &y) {
          const std::size_t i = x.info(), j = y.info();
          if (!improperly_intersect(pts, tris[i], tris[j])) return;
          if (result.intersecting_count < max_reported) {
            result.intersecting_pairs.push_back(static_cast<uint32_t>(std::min(i, j)));
            result.intersecting_pairs.push_back(static_cast<uint32_t>(std::max(i, j)));
          }
          ++result.intersecting_count;
        };
        CGAL::box_self_intersection_d(boxes.begin(), boxes.end(), report, std::ptrdiff_t(1000));
        return result;
      },
      [](int code) { return "CGAL threw code " + std::to_string(code); });
}

}  // namespace tomomesh
