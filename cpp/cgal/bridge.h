#pragma once

#include "rust/cxx.h"

namespace tomomesh {

struct SoupCheck;

SoupCheck cgal_check_triangle_soup(rust::Slice<const double> points,
                                   rust::Slice<const uint32_t> triangles, uint64_t max_reported);

}  // namespace tomomesh
