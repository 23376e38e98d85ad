// Reads a MEDIT mesh with CGAL's own reader (CGAL::IO::read_MEDIT into the
// triangulation of CGAL's tetrahedral remeshing) and prints, as JSON, its vertex
// count, whether the triangulation data structure is valid, and the cells per
// subdomain index.
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/IO/File_medit.h>
#include <CGAL/Mesh_3/tet_soup_to_c3t3.h>
#include <CGAL/Tetrahedral_remeshing/Remeshing_triangulation_3.h>

#include <fstream>
#include <iostream>
#include <map>

using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Triangulation = CGAL::Tetrahedral_remeshing::Remeshing_triangulation_3<Kernel>;

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: cgal_read_medit FILE.mesh\n";
    return 2;
  }
  std::ifstream in(argv[1]);
  Triangulation tr;
  // The reader prints progress on stdout; keep stdout for the JSON.
  std::streambuf* out = std::cout.rdbuf(std::cerr.rdbuf());
  const bool read = in && CGAL::IO::read_MEDIT(in, tr);
  std::cout.rdbuf(out);
  if (!read) {
    std::cerr << "CGAL::IO::read_MEDIT failed on " << argv[1] << "\n";
    return 1;
  }
  std::map<int, std::size_t> cells;
  for (auto c : tr.finite_cell_handles()) ++cells[c->subdomain_index()];
  std::cout << "{\"vertices\": " << tr.number_of_vertices()
            << ", \"valid\": " << (tr.tds().is_valid() ? "true" : "false") << ", \"cells\": {";
  bool first = true;
  for (const auto& [id, n] : cells) {
    std::cout << (first ? "" : ", ") << "\"" << id << "\": " << n;
    first = false;
  }
  std::cout << "}}\n";
  return 0;
}
