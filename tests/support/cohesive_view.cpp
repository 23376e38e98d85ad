// The C++ wrapper's cohesive view on a meshed scan: every wedge joins two copies
// of one triangle (the same points, different nodes), every node is a mesh node
// or a copy of one, and the tets keep their corners. Exits 1 with the reason
// when any of that fails; prints the counts otherwise.
#include <tomomesh.hpp>

#include <cstdint>
#include <cstdlib>
#include <iostream>

namespace {
[[noreturn]] void fail(const char *why) {
    std::cerr << why << "\n";
    std::exit(1);
}
}  // namespace

int main(int, char **argv) {
    try {
        tomomesh::Job job;
        job.set("labelling.sieve_radius_mm", 1.5);
        tomomesh::Mesh mesh = job.mesh_file(argv[1], 0.0);
        tomomesh::Cohesive split = mesh.cohesive("all");
        const std::size_t n_nodes = split.node_original.size();
        if (split.nodes.size() != 3 * n_nodes) fail("nodes and originals disagree");
        if (n_nodes <= mesh.num_nodes()) fail("no node was duplicated");
        if (split.tets.size() != mesh.tets().size()) fail("the tets changed in number");
        for (std::size_t i = 0; i < split.tets.size(); ++i) {
            if (split.node_original[split.tets[i]] != mesh.tets()[i]) fail("a tet moved a corner");
        }
        const std::size_t n_wedges = split.wedge_tags.size();
        if (n_wedges == 0 || split.wedges.size() != 6 * n_wedges) fail("no wedges");
        for (std::size_t w = 0; w < n_wedges; ++w) {
            for (int k = 0; k < 3; ++k) {
                const std::int32_t bottom = split.wedges[6 * w + k];
                const std::int32_t top = split.wedges[6 * w + k + 3];
                if (bottom == top) fail("a wedge on one node");
                for (int c = 0; c < 3; ++c) {
                    if (split.nodes[3 * bottom + c] != split.nodes[3 * top + c]) {
                        fail("a wedge's copies apart");
                    }
                }
            }
        }
        try {
            mesh.cohesive("everything");
            fail("a bad set of faces accepted");
        } catch (const tomomesh::Error &) {
        }
        std::cout << "wedges " << n_wedges << "\nnodes " << n_nodes << " " << mesh.num_nodes()
                  << "\n";
    } catch (const tomomesh::Error &e) {
        std::cerr << e.what() << "\n";
        return 2;
    }
    return 0;
}
