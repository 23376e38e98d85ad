//! The TetGen bridge. Private: the safe API is in `super`. Every call runs in a
//! child process through [`crate::shared::isolate`]: Debian's TetGen 1.5.0 frees its
//! memory before throwing and again while unwinding (SIGSEGV), and its `assert()`s
//! abort.
#![allow(unsafe_code)]

use crate::shared::isolate::{self, Decoder, Encoder, Failure, Message};

#[cxx::bridge(namespace = "tomomesh")]
mod bridge {
    struct TetgenOutput {
        points: Vec<f64>,
        tets: Vec<i32>,
        tet_regions: Vec<f64>,
        faces: Vec<i32>,
        face_markers: Vec<i32>,
    }

    unsafe extern "C++" {
        include!("tetgen/bridge.h");

        fn tetgen_tetrahedralize(
            switches: &str,
            points: &[f64],
            facet_offsets: &[u32],
            facet_vertices: &[i32],
            facet_markers: &[i32],
            regions: &[f64],
            holes: &[f64],
        ) -> Result<TetgenOutput>;
    }
}

/// The PLC as flat arrays, in TetGen's layout. Facets are single polygons.
pub(super) struct RawPlc<'a> {
    pub switches: &'a str,
    pub points: &'a [f64],
    pub facet_offsets: &'a [u32],
    pub facet_vertices: &'a [i32],
    pub facet_markers: &'a [i32],
    /// Per region: x, y, z, attribute, max volume (-1 for none).
    pub regions: &'a [f64],
    /// Per hole (a region left empty): x, y, z.
    pub holes: &'a [f64],
}

/// TetGen's output as flat arrays.
pub(super) struct RawMesh {
    pub points: Vec<f64>,
    pub tets: Vec<i32>,
    pub tet_regions: Vec<f64>,
    pub faces: Vec<i32>,
    pub face_markers: Vec<i32>,
}

impl Message for RawMesh {
    fn encode(&self, out: &mut Encoder) {
        out.f64s(&self.points);
        out.i32s(&self.tets);
        out.f64s(&self.tet_regions);
        out.i32s(&self.faces);
        out.i32s(&self.face_markers);
    }

    fn decode(input: &mut Decoder<'_>) -> Option<Self> {
        Some(RawMesh {
            points: input.f64s()?,
            tets: input.i32s()?,
            tet_regions: input.f64s()?,
            faces: input.i32s()?,
            face_markers: input.i32s()?,
        })
    }
}

/// Runs TetGen on `plc` in a child process; the failure carries what TetGen printed
/// (its diagnostics name the intersecting facets).
pub(super) fn tetrahedralize_isolated(plc: &RawPlc<'_>) -> Result<RawMesh, Failure> {
    isolate::run("TetGen", || {
        bridge::tetgen_tetrahedralize(
            plc.switches,
            plc.points,
            plc.facet_offsets,
            plc.facet_vertices,
            plc.facet_markers,
            plc.regions,
            plc.holes,
        )
        .map(|out| RawMesh {
            points: out.points,
            tets: out.tets,
            tet_regions: out.tet_regions,
            faces: out.faces,
            face_markers: out.face_markers,
        })
        .map_err(|e| e.what().to_string())
    })
}
