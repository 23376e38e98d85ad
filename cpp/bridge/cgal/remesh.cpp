// Isotropic remeshing of one surface patch (one face tag of the complex) with CGAL
// Polygon Mesh Processing. The patch border (its junction curves) and the vertices
// the caller marks are kept exactly, so neighbouring patches, remeshed apart, still
// share their borders: the complex stays conforming.
#include "cgal/bridge.h"
#include "common/guard.h"
#include "tomomesh/src/surface/cgal/ffi.rs.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/orient_polygon_soup.h>
#include <CGAL/Polygon_mesh_processing/polygon_soup_to_polygon_mesh.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh.h>

#include <map>
#include <vector>

namespace tomomesh {

namespace {
using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using Mesh = CGAL::Surface_mesh<Point>;
using Vertex = Mesh::Vertex_index;
namespace PMP = CGAL::Polygon_mesh_processing;
}  // namespace

FlatPatch cgal_remesh_patch(rust::Slice<const double> points,
                                rust::Slice<const uint32_t> triangles,
                                rust::Slice<const uint8_t> constrained, double target_edge_length,
                                uint32_t iterations) {
  return guarded(
      "CGAL isotropic remeshing",
      [&]() {
        const std::size_t np = points.size() / 3;
        if (constrained.size() != np) throw std::runtime_error("one constraint flag per point");
        std::vector<Point> pts;
        pts.reserve(np);
        for (std::size_t i = 0; i < np; ++i)
          pts.emplace_back(points[3 * i], points[3 * i + 1], points[3 * i + 2]);
        std::vector<std::vector<std::size_t>> polygons(triangles.size() / 3);
        for (std::size_t t = 0; t < polygons.size(); ++t) {
          for (int k = 0; k < 3; ++k) {
            const uint32_t v = triangles[3 * t + k];
            if (v >= np) throw std::runtime_error("triangle vertex index out of range");
            polygons[t].push_back(v);
          }
        }
        // Non-manifold vertices and edges of the patch are split into copies (appended
        // to the points); copies and their originals stay where they are.
        PMP::orient_polygon_soup(pts, polygons);
        if (!PMP::is_polygon_soup_a_polygon_mesh(polygons))
          throw std::runtime_error("the patch is not a polygon mesh even after splitting non-manifold vertices");
        std::map<Point, std::size_t> original_of;
        for (std::size_t i = 0; i < np; ++i) original_of.emplace(pts[i], i);
        Mesh mesh;
        PMP::polygon_soup_to_polygon_mesh(pts, polygons, mesh);
        if (mesh.number_of_vertices() != pts.size() || !CGAL::is_valid_polygon_mesh(mesh))
          throw std::runtime_error("the patch did not convert to a valid surface mesh");
        auto origin = mesh.add_property_map<Vertex, int64_t>("v:origin", -1).first;
        auto fixed = mesh.add_property_map<Vertex, bool>("v:fixed", false).first;
        std::vector<bool> fixed_source(np);
        for (std::size_t k = 0; k < np; ++k) fixed_source[k] = constrained[k] != 0;
        // polygon_soup_to_polygon_mesh adds the points in order; an original with
        // copies is fixed with them.
        std::size_t i = 0;
        for (Vertex v : mesh.vertices()) {
          const std::size_t source = i < np ? i : original_of.at(mesh.point(v));
          origin[v] = static_cast<int64_t>(source);
          if (i >= np) fixed_source[source] = true;
          ++i;
        }
        for (Vertex v : mesh.vertices()) fixed[v] = fixed_source[static_cast<std::size_t>(origin[v])];
        // A fixed vertex is held through its edges: constrained edges are neither
        // split, collapsed nor flipped, and their ends do not move. (A vertex
        // constrained on its own crashes CGAL 5.5's tangential relaxation, CGAL
        // issue 7345, when none of its edges is constrained.)
        auto held = mesh.add_property_map<Mesh::Edge_index, bool>("e:held", false).first;
        for (auto e : mesh.edges()) {
          const auto h = mesh.halfedge(e);
          if (fixed[mesh.source(h)] || fixed[mesh.target(h)] || mesh.is_border(e)) held[e] = true;
        }
        PMP::isotropic_remeshing(faces(mesh), target_edge_length, mesh,
                                 CGAL::parameters::number_of_iterations(iterations)
                                     .protect_constraints(true)
                                     .edge_is_constrained_map(held));
        mesh.collect_garbage();
        FlatPatch out;
        std::map<Vertex, uint32_t> index;
        for (Vertex v : mesh.vertices()) {
          index[v] = static_cast<uint32_t>(index.size());
          const Point &p = mesh.point(v);
          out.points.push_back(p.x());
          out.points.push_back(p.y());
          out.points.push_back(p.z());
          // Only kept vertices keep their identity: a moved one is new.
          out.kept.push_back(fixed[v] || mesh.is_border(v) ? origin[v] : -1);
        }
        for (auto f : mesh.faces()) {
          for (Vertex v : CGAL::vertices_around_face(mesh.halfedge(f), mesh))
            out.triangles.push_back(index.at(v));
        }
        return out;
      },
      [](int code) { return "CGAL threw code " + std::to_string(code); });
}

}  // namespace tomomesh
