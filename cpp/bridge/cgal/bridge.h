#pragma once

#include "rust/cxx.h"

namespace tomomesh {

struct SoupCheck;
struct FlatPatch;

SoupCheck cgal_check_triangle_soup(rust::Slice<const double> points,
                                   rust::Slice<const uint32_t> triangles, uint64_t max_reported);

FlatPatch cgal_remesh_patch(rust::Slice<const double> points,
                                rust::Slice<const uint32_t> triangles,
                                rust::Slice<const uint8_t> constrained, double target_edge_length,
                                uint32_t iterations);

}  // namespace tomomesh
