// TetGen shim: copies the PLC in, runs tetrahedralize(), copies the mesh out.
// It runs inside an isolated child process (see src/mesh/tetgen/ffi.rs) because
// Debian's TetGen 1.5.0 can crash while unwinding from its own errors.
#include "tetgen/bridge.h"

#include <cstdio>
#include <string>
#include <vector>

#include "common/guard.h"
#include "tetgen.h"
#include "tomomesh/src/mesh/tetgen/ffi.rs.h"

namespace tomomesh {

static std::string describe_tetgen_code(int code) {
  switch (code) {
    case 1: return "TetGen ran out of memory (code 1)";
    case 2: return "TetGen internal error (code 2)";
    case 3: return "TetGen detected a self-intersection in the input surfaces (code 3)";
    case 4: return "TetGen detected a very small input feature (code 4)";
    case 5: return "TetGen detected two very close input facets (code 5)";
    case 10: return "TetGen detected an input error (code 10)";
    default: return "TetGen failed with code " + std::to_string(code);
  }
}

TetgenOutput tetgen_tetrahedralize(rust::Str switches, rust::Slice<const double> points,
                                   rust::Slice<const uint32_t> facet_offsets,
                                   rust::Slice<const int32_t> facet_vertices,
                                   rust::Slice<const int32_t> facet_markers,
                                   rust::Slice<const double> regions,
                                   rust::Slice<const double> holes) {
  return guarded(
      "TetGen",
      [&]() {
        // Unbuffered, so that TetGen's diagnostics survive a crash of this process.
        std::setvbuf(stdout, nullptr, _IONBF, 0);
        tetgenio in;
        tetgenio out;
        in.firstnumber = 0;
        in.numberofpoints = static_cast<int>(points.size() / 3);
        in.pointlist = new REAL[points.size()];
        for (size_t i = 0; i < points.size(); ++i) in.pointlist[i] = points[i];

        const int nfacets = static_cast<int>(facet_markers.size());
        in.numberoffacets = nfacets;
        in.facetlist = new tetgenio::facet[nfacets];
        in.facetmarkerlist = new int[nfacets];
        for (int f = 0; f < nfacets; ++f) {
          tetgenio::facet &facet = in.facetlist[f];
          tetgenio::init(&facet);
          facet.numberofpolygons = 1;
          facet.polygonlist = new tetgenio::polygon[1];
          tetgenio::polygon &poly = facet.polygonlist[0];
          tetgenio::init(&poly);
          const uint32_t begin = facet_offsets[f];
          const uint32_t end = facet_offsets[f + 1];
          poly.numberofvertices = static_cast<int>(end - begin);
          poly.vertexlist = new int[end - begin];
          for (uint32_t k = begin; k < end; ++k) poly.vertexlist[k - begin] = facet_vertices[k];
          in.facetmarkerlist[f] = facet_markers[f];
        }

        in.numberofregions = static_cast<int>(regions.size() / 5);
        if (in.numberofregions > 0) {
          in.regionlist = new REAL[regions.size()];
          for (size_t i = 0; i < regions.size(); ++i) in.regionlist[i] = regions[i];
        }

        in.numberofholes = static_cast<int>(holes.size() / 3);
        if (in.numberofholes > 0) {
          in.holelist = new REAL[holes.size()];
          for (size_t i = 0; i < holes.size(); ++i) in.holelist[i] = holes[i];
        }

        std::string sw(switches.data(), switches.size());
        std::vector<char> sw_buf(sw.begin(), sw.end());
        sw_buf.push_back('\0');
        tetrahedralize(sw_buf.data(), &in, &out);

        TetgenOutput result;
        const int np = out.numberofpoints;
        result.points.reserve(static_cast<size_t>(np) * 3);
        for (int i = 0; i < np * 3; ++i) result.points.push_back(out.pointlist[i]);
        const int nt = out.numberoftetrahedra;
        if (out.numberofcorners != 4) throw std::runtime_error("expected linear tetrahedra");
        result.tets.reserve(static_cast<size_t>(nt) * 4);
        for (int i = 0; i < nt * 4; ++i) result.tets.push_back(out.tetrahedronlist[i]);
        result.tet_regions.reserve(nt);
        const int na = out.numberoftetrahedronattributes;
        for (int t = 0; t < nt; ++t) {
          result.tet_regions.push_back(na > 0 ? out.tetrahedronattributelist[t * na] : 0.0);
        }
        const int nf = out.numberoftrifaces;
        result.faces.reserve(static_cast<size_t>(nf) * 3);
        for (int i = 0; i < nf * 3; ++i) result.faces.push_back(out.trifacelist[i]);
        result.face_markers.reserve(nf);
        for (int i = 0; i < nf; ++i) {
          result.face_markers.push_back(out.trifacemarkerlist ? out.trifacemarkerlist[i] : 0);
        }
        return result;
      },
      describe_tetgen_code);
}

}  // namespace tomomesh
