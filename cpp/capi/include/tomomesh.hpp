// tomomesh: tomography scan -> conformal multi-region tetrahedral mesh. C++17 API.
// SPDX-License-Identifier: AGPL-3.0-or-later
//
// Header-only RAII wrapper of the C API (tomomesh.h). Failures throw
// tomomesh::Error, which carries the C status (the command line's exit code) and the
// library's message. Ownership and lifetimes:
// - Job, Mesh and Phantom own their C handle and free it in their destructor; they
//   move, they do not copy.
// - The spans a Mesh returns borrow its arrays: valid while the Mesh lives. A Mesh
//   outlives the Job that made it.
// - Threads: a Job and a Mesh may be used from several threads at once (the C
//   handles are thread-safe); a progress callback runs on the thread of the run.
#ifndef TOMOMESH_HPP
#define TOMOMESH_HPP

#include "tomomesh.h"

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <functional>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#if __cplusplus >= 202002L && __has_include(<span>)
#include <span>
#endif

namespace tomomesh {

#if defined(__cpp_lib_span)
template <class T>
using span = std::span<T>;
#else
/// A view of `size()` contiguous `T` (std::span where C++20 has it).
template <class T>
class span {
public:
    constexpr span() noexcept = default;
    constexpr span(T *data, std::size_t size) noexcept : data_(data), size_(size) {}
    constexpr T *data() const noexcept { return data_; }
    constexpr std::size_t size() const noexcept { return size_; }
    constexpr bool empty() const noexcept { return size_ == 0; }
    constexpr T &operator[](std::size_t i) const noexcept { return data_[i]; }
    constexpr T *begin() const noexcept { return data_; }
    constexpr T *end() const noexcept { return data_ + size_; }

private:
    T *data_ = nullptr;
    std::size_t size_ = 0;
};
#endif

/// A failed call: the status (its class) and the library's message (what went wrong
/// and how to fix it).
class Error : public std::runtime_error {
public:
    Error(TomomeshStatus status, const std::string &message)
        : std::runtime_error(message), status_(status) {}
    TomomeshStatus status() const noexcept { return status_; }

private:
    TomomeshStatus status_;
};

namespace detail {
inline void check(TomomeshStatus status, const char *message) {
    if (status != TOMOMESH_STATUS_OK) {
        throw Error(status, message != nullptr ? message : tomomesh_status_name(status));
    }
}
struct JobFree {
    void operator()(TomomeshJob *p) const noexcept { tomomesh_job_free(p); }
};
struct MeshFree {
    void operator()(TomomeshMesh *p) const noexcept { tomomesh_mesh_free(p); }
};
struct PhantomFree {
    void operator()(TomomeshPhantom *p) const noexcept { tomomesh_phantom_free(p); }
};
}  // namespace detail

/// The library's version, e.g. "0.1.0".
inline std::string_view version() { return tomomesh_version(); }

/// A grey volume in the caller's memory (read during a run only): samples in C order
/// (x fastest), dims (z, y, x), spacing and origin (x, y, z) in mm.
template <class Sample>
TomomeshVolume volume(const Sample *data, std::array<std::size_t, 3> dims_zyx,
                      std::array<double, 3> spacing_xyz,
                      std::array<double, 3> origin_xyz = {0.0, 0.0, 0.0}) {
    static_assert(std::is_same_v<Sample, std::uint8_t> || std::is_same_v<Sample, std::uint16_t> ||
                      std::is_same_v<Sample, float>,
                  "tomomesh reads uint8_t, uint16_t or float samples");
    TomomeshVolume v{};
    v.dtype = std::is_same_v<Sample, std::uint8_t>    ? TOMOMESH_DTYPE_U8
              : std::is_same_v<Sample, std::uint16_t> ? TOMOMESH_DTYPE_U16
                                                      : TOMOMESH_DTYPE_F32;
    v.data = data;
    for (int k = 0; k < 3; ++k) {
        v.dims[k] = dims_zyx[k];
        v.spacing[k] = spacing_xyz[k];
        v.origin[k] = origin_xyz[k];
    }
    return v;
}

/// An id and its name in a mesh's region or face tag table.
struct Name {
    std::int32_t id;
    std::string_view name;
};

/// A mesh split for zero-thickness cohesive elements (see `Mesh::cohesive`),
/// borrowed from its mesh: valid while the mesh lives.
struct Cohesive {
    /// The mesh's nodes, then the copies: x, y, z of each, in mm.
    span<const double> nodes;
    /// The mesh node each node is (a copy's original).
    span<const std::int32_t> node_original;
    /// The mesh's tets, in its order, each on its own region's copies.
    span<const std::int32_t> tets;
    /// Six node indices per wedge: 0-2 on the lower region's side, ordered so that
    /// their normal points to the higher region, 3-5 the copies on the other side.
    span<const std::int32_t> wedges;
    /// The face tag of each wedge.
    span<const std::int32_t> wedge_tags;
};

/// A tet mesh with a region id per tet and a tag per boundary and interface face.
class Mesh {
public:
    explicit Mesh(TomomeshMesh *handle) : handle_(handle) {
        detail::check(tomomesh_mesh_view(handle_.get(), &view_),
                      tomomesh_mesh_last_error(handle_.get()));
    }

    std::size_t num_nodes() const noexcept { return view_.n_nodes; }
    std::size_t num_tets() const noexcept { return view_.n_tets; }
    std::size_t num_faces() const noexcept { return view_.n_faces; }
    std::size_t nodes_per_tet() const noexcept { return view_.nodes_per_tet; }
    /// x, y, z of each node, in mm.
    span<const double> nodes() const noexcept { return {view_.nodes, 3 * view_.n_nodes}; }
    /// nodes_per_tet() node indices per tet, positively oriented.
    span<const std::int32_t> tets() const noexcept {
        return {view_.tets, view_.nodes_per_tet * view_.n_tets};
    }
    /// The same indices as 64-bit integers (made on the first call).
    span<const std::int64_t> tets_i64() const noexcept {
        return {tomomesh_mesh_tets_i64(handle_.get()), view_.nodes_per_tet * view_.n_tets};
    }
    span<const std::int32_t> tet_regions() const noexcept {
        return {view_.tet_region, view_.n_tets};
    }
    /// Three node indices per boundary or interface triangle.
    span<const std::int32_t> faces() const noexcept { return {view_.faces, 3 * view_.n_faces}; }
    /// Each face's tag: `top`, `bottom` or `lateral` for every face on that part of
    /// the sample surface, whatever region is behind it.
    span<const std::int32_t> face_tags() const noexcept { return {view_.face_tag, view_.n_faces}; }
    /// Each face's own tag: as `face_tags`, but `particle_<l>_cut_top` (`_bottom`,
    /// `_lateral`) where the sample surface cuts particle `l`.
    span<const std::int32_t> face_patches() const noexcept { return {view_.face_patch, view_.n_faces}; }

    /// `matrix`, `particle_<label>`, with their ids.
    std::vector<Name> regions() const { return table(tomomesh_mesh_regions); }
    /// `top`, `bottom`, `lateral`, `interface_<l>`, `particle_<l>_cut_<part>`, `contact_<a>_<b>`.
    std::vector<Name> tags() const { return table(tomomesh_mesh_tags); }
    /// The id of a region or face tag by name, or -1.
    std::int32_t region_id(const std::string &name) const {
        return tomomesh_mesh_region_id(handle_.get(), name.c_str());
    }
    std::int32_t tag_id(const std::string &name) const {
        return tomomesh_mesh_tag_id(handle_.get(), name.c_str());
    }
    /// The mesh split for cohesive elements on "interfaces" (matrix/particle),
    /// "contacts" (particle/particle) or "all" faces: each node on them has a copy
    /// per group of tets joined through faces without a wedge.
    Cohesive cohesive(const std::string &faces) const {
        TomomeshCohesiveView v{};
        detail::check(tomomesh_mesh_cohesive(handle_.get(), faces.c_str(), &v),
                      tomomesh_mesh_last_error(handle_.get()));
        return {{v.nodes, 3 * v.n_nodes},
                {v.node_original, v.n_nodes},
                {v.tets, 4 * v.n_tets},
                {v.wedges, 6 * v.n_wedges},
                {v.wedge_tag, v.n_wedges}};
    }

    /// The run's summary as JSON (quality, volumes, timings).
    std::string_view report_json() const { return tomomesh_mesh_report_json(handle_.get()); }

    /// Writes the mesh; `format` "msh", "msh41", "msh41b", "vtu", "inp", "mesh",
    /// "xdmf" (with its .h5 beside it), "dem", "stl" or "ply", or empty for the path's
    /// extension; `order` 2 for 10-node tets (not for "mesh").
    void write(const std::string &path, const std::string &format = {},
               unsigned order = 1) const {
        detail::check(tomomesh_mesh_write_order(handle_.get(), path.c_str(),
                                                format.empty() ? nullptr : format.c_str(),
                                                order),
                      tomomesh_mesh_last_error(handle_.get()));
    }

    TomomeshMesh *handle() const noexcept { return handle_.get(); }

private:
    std::vector<Name> table(std::size_t (*get)(const TomomeshMesh *, const TomomeshName **)) const {
        const TomomeshName *names = nullptr;
        std::size_t n = get(handle_.get(), &names);
        std::vector<Name> out;
        out.reserve(n);
        for (std::size_t i = 0; i < n; ++i) out.push_back({names[i].id, names[i].name});
        return out;
    }

    std::unique_ptr<TomomeshMesh, detail::MeshFree> handle_;
    TomomeshMeshView view_{};
};

/// A job: every parameter of a tomomesh run (the job file's keys) and its progress
/// callback.
class Job {
public:
    /// Told as each stage ends (stage name, fraction of the job done); return false
    /// to cancel the run, which then throws Error with TOMOMESH_STATUS_CANCELLED. An
    /// exception it throws cancels the run and is rethrown by the run.
    using Progress = std::function<bool(std::string_view stage, double fraction)>;

    Job() : handle_(tomomesh_job_new()), callback_(std::make_unique<Callback>()) {}

    /// Replaces the configuration with a job file (TOML).
    Job &load_config(const std::string &path) {
        return check(tomomesh_job_load_config(handle_.get(), path.c_str()));
    }
    /// Replaces the configuration with TOML text.
    Job &set_config_toml(const std::string &toml) {
        return check(tomomesh_job_set_config_toml(handle_.get(), toml.c_str()));
    }
    /// Sets a key (`"labelling.sieve_radius_mm"`) to a TOML value (`"1.5"`, `"true"`).
    Job &set(const std::string &key, const std::string &toml_value) {
        return check(tomomesh_job_set(handle_.get(), key.c_str(), toml_value.c_str()));
    }
    Job &set(const std::string &key, const char *toml_value) { return set(key, std::string(toml_value)); }
    /// Sets a key to a number or a boolean.
    template <class T, std::enable_if_t<std::is_arithmetic_v<T>, int> = 0>
    Job &set(const std::string &key, T value) {
        if constexpr (std::is_same_v<T, bool>) {
            return set(key, std::string(value ? "true" : "false"));
        } else if constexpr (std::is_integral_v<T>) {
            return set(key, std::to_string(value));
        } else {
            char text[32];
            std::snprintf(text, sizeof text, "%.17g", static_cast<double>(value));
            return set(key, std::string(text));
        }
    }
    /// The configuration as TOML, every key with its value.
    std::string config_toml() const {
        std::unique_ptr<char, void (*)(char *)> text(tomomesh_job_config_toml(handle_.get()),
                                                     tomomesh_string_free);
        return text ? std::string(text.get()) : std::string();
    }

    /// Sets (or, with an empty function, removes) the progress callback; set it before
    /// runs start, not while one is under way.
    Job &on_progress(Progress progress) {
        {
            std::lock_guard<std::mutex> lock(callback_->mutex);
            callback_->progress = std::move(progress);
        }
        return check(tomomesh_job_set_progress(handle_.get(), callback_->progress ? &Job::trampoline : nullptr,
                                               callback_.get()));
    }

    /// The whole job on a volume in memory (see tomomesh::volume).
    Mesh mesh(const TomomeshVolume &volume) {
        TomomeshMesh *out = nullptr;
        TomomeshStatus status = tomomesh_job_mesh_volume(handle_.get(), &volume, &out);
        return finish(status, out);
    }
    /// The whole job on a scan file; `voxel_size_mm` 0 takes it from the file.
    Mesh mesh_file(const std::string &path, double voxel_size_mm = 0.0) {
        TomomeshMesh *out = nullptr;
        TomomeshStatus status = tomomesh_job_mesh_file(handle_.get(), path.c_str(), voxel_size_mm, &out);
        return finish(status, out);
    }

    TomomeshJob *handle() const noexcept { return handle_.get(); }

private:
    struct Callback {
        std::mutex mutex;
        Progress progress;
        std::exception_ptr error;
    };

    static bool trampoline(void *user_data, const char *stage, double fraction) noexcept {
        auto *callback = static_cast<Callback *>(user_data);
        try {
            return callback->progress(stage, fraction);
        } catch (...) {
            std::lock_guard<std::mutex> lock(callback->mutex);
            callback->error = std::current_exception();
            return false;
        }
    }

    Job &check(TomomeshStatus status) {
        detail::check(status, tomomesh_job_last_error(handle_.get()));
        return *this;
    }

    Mesh finish(TomomeshStatus status, TomomeshMesh *out) {
        if (status == TOMOMESH_STATUS_CANCELLED) {
            std::exception_ptr error;
            {
                std::lock_guard<std::mutex> lock(callback_->mutex);
                std::swap(error, callback_->error);
            }
            if (error) std::rethrow_exception(error);
        }
        check(status);
        return Mesh(out);
    }

    std::unique_ptr<TomomeshJob, detail::JobFree> handle_;
    // On the heap, so that the C side's user data survives moves of the Job.
    std::unique_ptr<Callback> callback_;
};

/// A synthetic concrete scan (the demo's phantom) with its truth.
class Phantom {
public:
    Phantom(std::size_t size, std::uint64_t seed, bool xray = false) {
        TomomeshPhantom *out = nullptr;
        detail::check(tomomesh_phantom_generate(size, seed, xray, &out), tomomesh_last_error());
        handle_.reset(out);
    }
    /// The scan (u16), borrowed while the Phantom lives.
    TomomeshVolume volume() const noexcept { return tomomesh_phantom_volume(handle_.get()); }
    std::size_t particles(bool above_sieve = false) const noexcept {
        return tomomesh_phantom_particles(handle_.get(), above_sieve);
    }
    /// Writes scan.tif, truth_labels.tif and truth.json into `dir`.
    void write(const std::string &dir) const {
        detail::check(tomomesh_phantom_write(handle_.get(), dir.c_str()), tomomesh_last_error());
    }

private:
    std::unique_ptr<TomomeshPhantom, detail::PhantomFree> handle_;
};

}  // namespace tomomesh

#endif  // TOMOMESH_HPP
