// Steady heat conduction through a scanned concrete sample, on the mesh tomomesh
// makes through its C++ API: linear (P1) tetrahedral finite elements, a
// conductivity per region (matrix, aggregates), temperature 1 on the top face and
// 0 on the bottom one, insulated sides, a Jacobi-preconditioned conjugate-gradient
// solve, and the effective conductivity k_eff = Q H^2 / V (Q the heat flow through
// the top, H the height, V the volume), next to the Hashin-Shtrikman bounds at the
// mesh's volume fractions.
//
//   conduction SCAN.tif [--voxel-size MM] [--sieve-radius MM] [--config JOB.toml]
//              [--set KEY=VALUE]... [--k-matrix K] [--k-aggregate K]
//
// Build against the installed library: see CMakeLists.txt beside this file, or
//   c++ -std=c++17 -O2 conduction.cpp $(pkg-config --cflags --libs tomomesh)
#include <tomomesh.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>
#include <utility>
#include <vector>

namespace {

struct Options {
    std::string scan;
    double voxel_size = 0.0;
    double sieve_radius = -1.0;
    std::string config;
    std::vector<std::pair<std::string, std::string>> settings;
    double k_matrix = 1.0;
    double k_aggregate = 3.0;
};

[[noreturn]] void usage(const char *problem) {
    std::cerr << "conduction: " << problem << "\n"
              << "usage: conduction SCAN.tif [--voxel-size MM] [--sieve-radius MM] [--config JOB.toml]\n"
              << "                  [--set KEY=VALUE]... [--k-matrix K] [--k-aggregate K]\n";
    std::exit(2);
}

double positive(const char *text, const char *what) {
    char *end = nullptr;
    double value = std::strtod(text, &end);
    if (end == text || *end != '\0' || !(value > 0.0) || !std::isfinite(value)) usage(what);
    return value;
}

Options parse(int argc, char **argv) {
    Options o;
    for (int i = 1; i < argc; ++i) {
        std::string arg = argv[i];
        auto value = [&](const char *what) {
            if (i + 1 >= argc) usage(what);
            return argv[++i];
        };
        if (arg == "--voxel-size") {
            o.voxel_size = positive(value("--voxel-size needs a length in mm"), "bad --voxel-size");
        } else if (arg == "--sieve-radius") {
            o.sieve_radius = positive(value("--sieve-radius needs a radius in mm"), "bad --sieve-radius");
        } else if (arg == "--config") {
            o.config = value("--config needs a job file");
        } else if (arg == "--set") {
            std::string kv = value("--set needs KEY=VALUE");
            auto eq = kv.find('=');
            if (eq == std::string::npos) usage("--set needs KEY=VALUE");
            o.settings.emplace_back(kv.substr(0, eq), kv.substr(eq + 1));
        } else if (arg == "--k-matrix") {
            o.k_matrix = positive(value("--k-matrix needs a conductivity"), "bad --k-matrix");
        } else if (arg == "--k-aggregate") {
            o.k_aggregate = positive(value("--k-aggregate needs a conductivity"), "bad --k-aggregate");
        } else if (!arg.empty() && arg[0] == '-') {
            usage(("unknown option " + arg).c_str());
        } else if (o.scan.empty()) {
            o.scan = arg;
        } else {
            usage("one scan only");
        }
    }
    if (o.scan.empty()) usage("no scan given");
    return o;
}

using Vec3 = std::array<double, 3>;

Vec3 sub(const Vec3 &a, const Vec3 &b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 cross(const Vec3 &a, const Vec3 &b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double dot(const Vec3 &a, const Vec3 &b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// Gradients of the four barycentric (P1 shape) functions of a tet; returns its volume.
double shape_gradients(const std::array<Vec3, 4> &p, std::array<Vec3, 4> &g) {
    Vec3 e1 = sub(p[1], p[0]), e2 = sub(p[2], p[0]), e3 = sub(p[3], p[0]);
    double det = dot(e1, cross(e2, e3));
    g[1] = cross(e2, e3);
    g[2] = cross(e3, e1);
    g[3] = cross(e1, e2);
    for (int k = 1; k < 4; ++k)
        for (double &c : g[k]) c /= det;
    for (int c = 0; c < 3; ++c) g[0][c] = -(g[1][c] + g[2][c] + g[3][c]);
    return det / 6.0;
}

// A symmetric sparse matrix in compressed rows.
struct Csr {
    std::vector<std::size_t> start;
    std::vector<int> column;
    std::vector<double> value;

    std::size_t find(int row, int col) const {
        auto first = column.begin() + static_cast<std::ptrdiff_t>(start[row]);
        auto last = column.begin() + static_cast<std::ptrdiff_t>(start[row + 1]);
        return static_cast<std::size_t>(std::lower_bound(first, last, col) - column.begin());
    }
    void multiply(const std::vector<double> &x, std::vector<double> &y) const {
        for (std::size_t i = 0; i + 1 < start.size(); ++i) {
            double sum = 0.0;
            for (std::size_t k = start[i]; k < start[i + 1]; ++k) sum += value[k] * x[column[k]];
            y[i] = sum;
        }
    }
};

// Hashin-Shtrikman bound with phase `a` as the reference: conductivities ka, kb,
// volume fraction fb of phase b.
double hashin_shtrikman(double ka, double kb, double fb) {
    if (ka == kb) return ka;
    return ka + fb / (1.0 / (kb - ka) + (1.0 - fb) / (3.0 * ka));
}

}  // namespace

int main(int argc, char **argv) {
    Options options = parse(argc, argv);
    try {
        tomomesh::Job job;
        if (!options.config.empty()) job.load_config(options.config);
        for (auto &[key, value] : options.settings) job.set(key, value);
        if (options.sieve_radius > 0.0) job.set("labelling.sieve_radius_mm", options.sieve_radius);
        job.on_progress([](std::string_view stage, double fraction) {
            std::cerr << "  " << stage << " done (" << static_cast<int>(100.0 * fraction) << " %)\n";
            return true;
        });
        tomomesh::Mesh mesh = job.mesh_file(options.scan, options.voxel_size);

        const auto nodes = mesh.nodes();
        const auto tets = mesh.tets();
        const auto regions = mesh.tet_regions();
        const std::size_t n = mesh.num_nodes();
        const std::int32_t matrix = mesh.region_id("matrix");
        std::cout << "mesh: " << n << " nodes, " << mesh.num_tets() << " tets, " << mesh.regions().size()
                  << " regions\n";

        // The electrodes: nodes of the faces tagged top and bottom (every face on
        // those planes, the particles' as well as the matrix's).
        const std::int32_t top = mesh.tag_id("top"), bottom = mesh.tag_id("bottom");
        if (top < 0 || bottom < 0) throw std::runtime_error("the mesh has no top or bottom face");
        const auto faces = mesh.faces();
        const auto face_tags = mesh.face_tags();
        double z_top = -INFINITY, z_bottom = INFINITY;
        for (std::size_t f = 0; f < mesh.num_faces(); ++f)
            for (int k = 0; k < 3; ++k) {
                double z = nodes[3 * faces[3 * f + k] + 2];
                if (face_tags[f] == top) z_top = std::max(z_top, z);
                if (face_tags[f] == bottom) z_bottom = std::min(z_bottom, z);
            }
        const double height = z_top - z_bottom;

        // 0 free, 1 top (T = 1), 2 bottom (T = 0).
        std::vector<char> fixed(n, 0);
        for (std::size_t f = 0; f < mesh.num_faces(); ++f) {
            char side = face_tags[f] == top ? 1 : face_tags[f] == bottom ? 2 : 0;
            if (side != 0)
                for (int k = 0; k < 3; ++k) fixed[faces[3 * f + k]] = side;
        }

        // The sparsity pattern: each node with the nodes it shares a tet with.
        std::vector<std::vector<int>> neighbours(n);
        for (std::size_t t = 0; t < mesh.num_tets(); ++t)
            for (int a = 0; a < 4; ++a)
                for (int b = 0; b < 4; ++b) neighbours[tets[4 * t + a]].push_back(tets[4 * t + b]);
        Csr A;
        A.start.assign(n + 1, 0);
        for (std::size_t i = 0; i < n; ++i) {
            auto &row = neighbours[i];
            std::sort(row.begin(), row.end());
            row.erase(std::unique(row.begin(), row.end()), row.end());
            A.start[i + 1] = A.start[i] + row.size();
            A.column.insert(A.column.end(), row.begin(), row.end());
            std::vector<int>().swap(row);
        }
        A.value.assign(A.column.size(), 0.0);

        // Element matrices k V grad(phi_a) . grad(phi_b).
        double volume = 0.0, aggregate_volume = 0.0;
        for (std::size_t t = 0; t < mesh.num_tets(); ++t) {
            std::array<Vec3, 4> p, g;
            for (int a = 0; a < 4; ++a)
                for (int c = 0; c < 3; ++c) p[a][c] = nodes[3 * tets[4 * t + a] + c];
            double v = shape_gradients(p, g);
            bool is_matrix = regions[t] == matrix;
            double k = is_matrix ? options.k_matrix : options.k_aggregate;
            volume += v;
            if (!is_matrix) aggregate_volume += v;
            for (int a = 0; a < 4; ++a)
                for (int b = 0; b < 4; ++b) {
                    int i = tets[4 * t + a], j = tets[4 * t + b];
                    A.value[A.find(i, j)] += k * v * dot(g[a], g[b]);
                }
        }

        // CG on the free nodes, the electrodes' temperatures fixed.
        std::vector<double> x(n, 0.0), r(n), z(n), p(n), q(n), diagonal(n);
        for (std::size_t i = 0; i < n; ++i) {
            x[i] = fixed[i] == 1 ? 1.0 : 0.0;
            diagonal[i] = A.value[A.find(static_cast<int>(i), static_cast<int>(i))];
        }
        A.multiply(x, q);
        for (std::size_t i = 0; i < n; ++i) r[i] = fixed[i] ? 0.0 : -q[i];
        auto norm = [](const std::vector<double> &v) {
            double s = 0.0;
            for (double e : v) s += e * e;
            return std::sqrt(s);
        };
        const double r0 = norm(r);
        for (std::size_t i = 0; i < n; ++i) z[i] = r[i] / diagonal[i];
        p = z;
        double rz = 0.0;
        for (std::size_t i = 0; i < n; ++i) rz += r[i] * z[i];
        int iterations = 0;
        double residual = r0 > 0.0 ? 1.0 : 0.0;
        const int max_iterations = 20 * static_cast<int>(n) + 100;
        while (residual > 1e-12 && iterations < max_iterations) {
            A.multiply(p, q);
            double pq = 0.0;
            for (std::size_t i = 0; i < n; ++i) {
                if (fixed[i]) q[i] = 0.0;
                pq += p[i] * q[i];
            }
            double alpha = rz / pq;
            for (std::size_t i = 0; i < n; ++i) {
                x[i] += alpha * p[i];
                r[i] -= alpha * q[i];
            }
            residual = norm(r) / r0;
            ++iterations;
            double rz_next = 0.0;
            for (std::size_t i = 0; i < n; ++i) {
                z[i] = r[i] / diagonal[i];
                rz_next += r[i] * z[i];
            }
            double beta = rz_next / rz;
            rz = rz_next;
            for (std::size_t i = 0; i < n; ++i) p[i] = z[i] + beta * p[i];
        }
        if (residual > 1e-12) throw std::runtime_error("conjugate gradients did not converge");

        // The heat flow through each electrode: the sum of its nodes' reactions.
        A.multiply(x, q);
        double flow_top = 0.0, flow_bottom = 0.0;
        for (std::size_t i = 0; i < n; ++i) {
            if (fixed[i] == 1) flow_top += q[i];
            if (fixed[i] == 2) flow_bottom -= q[i];
        }
        const double k_eff = flow_top * height * height / volume;
        const double f = aggregate_volume / volume;
        const double bound_a = hashin_shtrikman(options.k_matrix, options.k_aggregate, f);
        const double bound_b = hashin_shtrikman(options.k_aggregate, options.k_matrix, 1.0 - f);
        std::printf("cg: %d iterations, relative residual %.3g\n", iterations, residual);
        std::printf("height: %.9g mm, volume: %.9g mm^3\n", height, volume);
        std::printf("heat flow: top %.12g, bottom %.12g\n", flow_top, flow_bottom);
        std::printf("effective conductivity: %.12g\n", k_eff);
        std::printf("hashin-shtrikman bounds: %.12g %.12g\n", std::min(bound_a, bound_b), std::max(bound_a, bound_b));
        std::printf("aggregate fraction: %.9g\n", f);
        return 0;
    } catch (const tomomesh::Error &e) {
        std::cerr << "conduction: tomomesh failed (" << tomomesh_status_name(e.status()) << "): " << e.what() << "\n";
        return static_cast<int>(e.status());
    } catch (const std::exception &e) {
        std::cerr << "conduction: " << e.what() << "\n";
        return 1;
    }
}
