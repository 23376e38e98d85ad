//! Two meshes side by side: what `tomomesh compare` prints.

use std::path::Path;

use tomomesh::report::{Comparison, MatchCounts, MeshSide};

use super::print_out;

/// `compare`: the two meshes side by side, then how their particles and interfaces
/// agree.
pub fn compare(c: &Comparison, a: &Path, b: &Path, json: Option<&Path>) {
    let mut out = String::new();
    side_by_side(&mut out, c, a, b);
    outln!(out, "");
    agreement(&mut out, c);
    if let Some(path) = json {
        outln!(out, "wrote {}", path.display());
    }
    print_out(&out);
}

/// The two meshes' counts, volumes and quality in two columns.
fn side_by_side(out: &mut String, c: &Comparison, a: &Path, b: &Path) {
    let (sa, sb) = (&c.a, &c.b);
    outln!(out, "{:<34} {:>16} {:>16}", "", "A", "B");
    let file = |p: &Path| {
        p.file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned())
    };
    outln!(out, "{:<34} {:>16} {:>16}", "file", file(a), file(b));
    outln!(out, "{:<34} {:>16} {:>16}", "nodes", sa.nodes, sb.nodes);
    outln!(out, "{:<34} {:>16} {:>16}", "tets", sa.tets, sb.tets);
    outln!(
        out,
        "{:<34} {:>16} {:>16}",
        "regions",
        sa.regions,
        sb.regions
    );
    let matrix = |s: &MeshSide| format!("{} ({})", s.matrix_region, s.matrix_region_name);
    outln!(
        out,
        "{:<34} {:>16} {:>16}",
        "matrix region",
        matrix(sa),
        matrix(sb)
    );
    let kind = |s: &MeshSide| {
        if s.particles_from_components {
            "pieces"
        } else {
            "regions"
        }
    };
    outln!(
        out,
        "{:<34} {:>16} {:>16}",
        "particles are",
        kind(sa),
        kind(sb)
    );
    outln!(
        out,
        "{:<34} {:>16} {:>16}",
        "particles",
        sa.particles,
        sb.particles
    );
    outln!(
        out,
        "{:<34} {:>16.3} {:>16.3}",
        "volume (mm^3)",
        sa.volume_mm3,
        sb.volume_mm3
    );
    outln!(
        out,
        "{:<34} {:>15.2}% {:>15.2}%",
        "aggregate fraction",
        100.0 * c.aggregate_fraction_a,
        100.0 * c.aggregate_fraction_b
    );
    outln!(
        out,
        "{:<34} {:>16.2} {:>16.2}",
        "min dihedral (deg)",
        sa.min_dihedral_deg,
        sb.min_dihedral_deg
    );
    outln!(
        out,
        "{:<34} {:>16.2} {:>16.2}",
        "max dihedral (deg)",
        sa.max_dihedral_deg,
        sb.max_dihedral_deg
    );
    let bins = &c.dihedral_bins_deg;
    for (i, lo) in bins.iter().enumerate() {
        let label = match bins.get(i + 1) {
            Some(hi) => format!("  tets with min dihedral {lo:>2}-{hi:<2}"),
            None => format!("  tets with min dihedral {lo:>2}+"),
        };
        outln!(
            out,
            "{:<34} {:>16} {:>16}",
            label,
            sa.min_dihedral_histogram[i],
            sb.min_dihedral_histogram[i]
        );
    }
    let counts =
        |m: &MatchCounts| format!("{}/{}/{}/{}", m.matched, m.merged, m.split, m.unmatched);
    outln!(
        out,
        "{:<34} {:>16} {:>16}",
        "matched/merged/split/unmatched",
        counts(&c.matches_a),
        counts(&c.matches_b)
    );
}

/// How the particles and the interfaces of the two agree, and a warning when the
/// meshes are in different frames.
fn agreement(out: &mut String, c: &Comparison) {
    let (sa, sb) = (&c.a, &c.b);
    outln!(
        out,
        "matched 1:1: {:.1} % of A's particles (IoU >= min, mutual best overlap)",
        100.0 * c.matched_fraction
    );
    if !c.pairs.is_empty() {
        outln!(
            out,
            "matched pairs: |volume difference| median {:.2} %, max {:.2} %; centroid distance median {:.3} mm, max {:.3} mm; IoU median {:.3}, min {:.3}",
            100.0 * c.median_abs_volume_difference,
            100.0 * c.max_abs_volume_difference,
            c.median_centroid_distance_mm,
            c.max_centroid_distance_mm,
            c.median_iou,
            c.min_iou
        );
    }
    outln!(
        out,
        "aggregate phase IoU {:.3}; total volume difference {:+.3} %",
        c.aggregate_iou,
        100.0 * c.total_volume_difference
    );
    match &c.interface {
        Some(i) => outln!(
            out,
            "interfaces: Hausdorff {:.3} mm (A->B {:.3}, B->A {:.3}), mean {:.4} mm ({} + {} samples)",
            i.hausdorff_mm,
            i.a_to_b_max_mm,
            i.b_to_a_max_mm,
            i.mean_mm,
            i.samples_a,
            i.samples_b
        ),
        None => outln!(out, "interfaces: not measured (the meshes hardly overlap, see below)"),
    }
    outln!(out, "grid step {:.4} mm", c.grid_step_mm);
    if c.frames_differ {
        let bbox = |s: &MeshSide| {
            format!(
                "x {:.4}..{:.4}, y {:.4}..{:.4}, z {:.4}..{:.4}",
                s.bbox_min_mm[0],
                s.bbox_max_mm[0],
                s.bbox_min_mm[1],
                s.bbox_max_mm[1],
                s.bbox_min_mm[2],
                s.bbox_max_mm[2]
            )
        };
        outln!(
            out,
            "warning: the meshes hardly overlap (A {}; B {}): are they in one unit and frame? \
             --scale-b 1000 takes a mesh in metres, --scale-b VOXEL_MM one in voxels, --offset-b X,Y,Z moves it",
            bbox(sa),
            bbox(sb)
        );
    }
}
