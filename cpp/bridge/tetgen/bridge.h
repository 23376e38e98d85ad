#pragma once

#include "rust/cxx.h"

namespace tomomesh {

struct TetgenOutput;

TetgenOutput tetgen_tetrahedralize(rust::Str switches, rust::Slice<const double> points,
                                   rust::Slice<const uint32_t> facet_offsets,
                                   rust::Slice<const int32_t> facet_vertices,
                                   rust::Slice<const int32_t> facet_markers,
                                   rust::Slice<const double> regions,
                                   rust::Slice<const double> holes);

}  // namespace tomomesh
