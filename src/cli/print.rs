//! What the commands print: one-line summaries of each run.

use std::path::Path;

use tomomesh::imageops::PolarityReading;
use tomomesh::labelling::PoreMode;
use tomomesh::phantom::Truth;
use tomomesh::pipeline::{
    DemoRun, LabelRun, LabellingReport, MeshRun, MeshSummary, ScanInfo, SurfaceRun,
};
use tomomesh::report::{Comparison, MatchCounts, MeshSide};
use tomomesh::surface::Smoothing;

/// Appends a line to a report string.
macro_rules! outln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

/// Prints a report; a closed pipe (`| head`) is not an error.
pub fn print_out(text: &str) {
    use std::io::Write;
    let _ = std::io::stdout().lock().write_all(text.as_bytes());
}

fn paths(written: &[std::path::PathBuf]) -> String {
    written
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// What the fit and the flat-field correction found, for the one-line summary.
fn fit_note(r: &LabellingReport) -> String {
    let mut note = String::new();
    if let Some(f) = &r.imaging.sample_fit {
        let walls = [
            ("side", f.lateral_wall_mm),
            ("bottom", f.bottom_wall_mm),
            ("top", f.top_wall_mm),
        ];
        for (place, mm) in walls.iter().filter(|w| w.1 > 0.0) {
            note += &format!(", container wall {mm:.2} mm at the {place} left out");
        }
    }
    if r.imaging.flattening.cupping_percent != 0.0 {
        note += &format!(
            ", cupping {:+.1} % corrected",
            r.imaging.flattening.cupping_percent
        );
    }
    note
}

/// The phases, the noise and the contrast-to-noise ratio the imaging measured, and
/// its warning, as lines (empty without a mixture fit).
fn imaging_lines(r: &LabellingReport) -> String {
    let i = &r.imaging;
    let mut out = String::new();
    if let Some(c) = &i.classes {
        out += &format!(
            "imaging: mortar {:.1}, aggregate {:.1}, pores {:.1} % of the phases' voxels",
            c.mortar.mean,
            c.aggregate.mean,
            100.0 * c.pores.weight
        );
        if let Some(n) = &i.noise {
            out += &format!(
                "; noise in the mortar {:.1} -> {:.1}, contrast-to-noise {:.1} -> {:.1}",
                n.mortar_sigma_raw, n.mortar_sigma_denoised, n.cnr_raw, n.cnr_denoised
            );
        }
        if let Some(blur) = i.boundary_blur_vox {
            out += &format!("; boundary blur {blur:.2} vox");
        }
        if i.boundaries_on_denoised {
            out += "; boundaries on the denoised image";
        }
        out.push('\n');
    }
    if let Some(w) = i.noise.as_ref().and_then(|n| n.warning.as_deref()) {
        out += &format!("warning: {w}\n");
    }
    if let Some(w) = i
        .polarity_evidence
        .as_ref()
        .and_then(|e| e.warning.as_deref())
    {
        out += &format!("warning: {w}\n");
    }
    out
}

fn inferred(r: &LabellingReport) -> String {
    let bodies = |reading: Option<PolarityReading>| {
        reading.map_or("none fitted".to_string(), |b| {
            format!("{} bodies", b.bodies)
        })
    };
    match (r.imaging.polarity_inferred, &r.imaging.polarity_evidence) {
        (true, Some(e)) => format!(
            " (inferred: aggregates read darker {}, read brighter {})",
            bodies(e.dark),
            bodies(e.bright)
        ),
        (true, None) => " (inferred: the minority phase)".to_string(),
        (false, _) => String::new(),
    }
}

pub fn phantom(truth: &Truth, size: usize, out: &Path, seconds: f64) {
    let t = truth;
    print_out(&format!(
        "phantom {size}^3, seed {}, {} contrast, voxel {:.4} mm: {} aggregates ({} above the {} mm sieve radius), aggregate fraction {:.3}, {} near-touching pairs, {} pores -> {} ({:.1} s)\n",
        t.seed,
        t.contrast,
        t.voxel_size_mm,
        t.aggregates.len(),
        t.aggregates.iter().filter(|a| a.above_sieve).count(),
        t.sieve_radius_mm,
        t.volume_fractions.aggregates,
        t.near_touching_pairs.len(),
        t.pores,
        out.display(),
        seconds
    ));
}

pub fn demo(run: &DemoRun, size: usize) {
    let t = &run.truth;
    print_out(&format!(
        "phantom: {size}^3 voxels of {:.4} mm, {} aggregates ({} above the {} mm sieve radius) in {:.1} s -> {}\n",
        t.voxel_size_mm,
        t.aggregates.len(),
        t.aggregates.iter().filter(|a| a.above_sieve).count(),
        t.sieve_radius_mm,
        run.phantom_seconds,
        run.scan.display()
    ));
    mesh(&run.mesh);
}

pub fn mesh(run: &MeshRun) {
    summary(&run.summary, run.seconds);
    print_out(&format!("wrote {}\n", paths(&run.written)));
}

fn summary(s: &MeshSummary, seconds: f64) {
    let mut out = String::new();
    let l = &s.labelling;
    outln!(
        out,
        "sample: {}{}; polarity {:?}{}; thresholds air {:.1}, aggregate {:.1}",
        l.imaging.sample.describe(),
        fit_note(l),
        l.imaging.polarity,
        inferred(l),
        l.imaging.air_threshold,
        l.imaging.aggregate_threshold
    );
    out += &imaging_lines(l);
    outln!(
        out,
        "particles: {} labelled, {} removed by the {:.3} mm sieve, {} in, {} meshed",
        l.labels.particles_labelled,
        l.labels.sieve.particles_removed,
        l.labels.sieve.cutoff_radius_mm,
        s.particles_in,
        s.particles_meshed
    );
    if let (Some(p), Some(r)) = (&s.pores, &l.labels.pores) {
        outln!(
            out,
            "pores: {} found, {} below the {:.3} mm pore cutoff left as matrix, {} meshed as {}; pore fraction {:.4} (labels {:.4}), volume error median {:.3} %, worst {:.3} % (pore {})",
            r.found,
            r.removed,
            r.cutoff_radius_mm,
            p.meshed,
            match p.mode {
                PoreMode::Void => "holes",
                _ => "regions",
            },
            p.volume_fraction,
            p.label_volume_fraction,
            100.0 * p.volume_errors.median,
            100.0 * p.volume_errors.worst,
            p.volume_errors.worst_region
        );
    }
    let ss = &s.surface_stage;
    let volume_error = match &ss.remesh {
        Some(r) if r.failed.is_none() => r.max_particle_volume_error,
        _ => ss.smoothing.max_particle_volume_error,
    };
    let remeshed = match &ss.remesh {
        Some(r) if r.failed.is_none() => format!(", remeshed to {}", remesh_sizes(r)),
        Some(_) => ", remeshing not applied (see the JSON summary)".to_string(),
        None => String::new(),
    };
    outln!(
        out,
        "surface: {} triangles, {:?} smoothing, largest move {:.2} voxel, particle volumes within {:.3} %{}",
        ss.triangles,
        ss.smoothing.smoothing.unwrap_or(Smoothing::None),
        ss.smoothing.max_displacement_vox,
        100.0 * volume_error,
        remeshed
    );
    outln!(
        out,
        "mesh: {} nodes, {} tets, {} boundary/interface faces, {} regions, {} face tags",
        s.nodes,
        s.tets,
        s.boundary_faces,
        s.regions,
        s.face_tags.len()
    );
    if s.pocket_tets_relabelled > 0 {
        outln!(
            out,
            "  cavity tets relabelled: {} (sealed off by the surfaces, no seed reached them; each took the label its faces give)",
            s.pocket_tets_relabelled
        );
    }
    let i = &s.improvement;
    if i.passes > 0 {
        outln!(
            out,
            "sliver removal: {} tets of quality below {} deg before, {} after, in {} rounds: {} edges removed, {} 2-3 flips, {} vertex moves ({} surface vertices slid, farthest {:.3} mm), {} slivers reassigned and {} dropped (largest region volume change {:.3} %)",
            i.tets_below_target_before,
            i.target_deg,
            i.tets_below_target_after,
            i.passes,
            i.edges_removed,
            i.flips_2_3,
            i.vertices_moved,
            i.surface_vertices_moved,
            i.largest_surface_move_mm,
            i.slivers_reassigned,
            i.slivers_dropped,
            100.0 * i.max_region_volume_change
        );
    }
    let q = &s.quality;
    outln!(
        out,
        "quality: dihedral {:.2}..{:.2} deg, {:.2} % of tets with all angles >= 20 deg, {} below 10 deg, {} below 5 deg, {} above 165 deg, min radius ratio {:.3}, {} non-positive",
        q.min_dihedral_deg,
        q.max_dihedral_deg,
        100.0 * q.share_min_dihedral_at_least_20,
        q.tets_below_10_deg,
        q.tets_below_5_deg,
        q.tets_above_165_deg,
        q.min_radius_ratio,
        q.non_positive_tets
    );
    let b = &q.bound;
    if q.bound_met {
        outln!(
            out,
            "quality bound met: dihedral {}..{} deg, {:.0} % of tets >= 20 deg",
            b.min_dihedral_deg,
            b.max_dihedral_deg,
            100.0 * b.min_share_at_least_20
        );
    } else {
        outln!(
            out,
            "quality bound (dihedral {}..{} deg, {:.0} % of tets >= 20 deg) not met: {}",
            b.min_dihedral_deg,
            b.max_dihedral_deg,
            100.0 * b.min_share_at_least_20,
            q.bound_failures.join("; ")
        );
        if let Some(w) = q.worst.first() {
            let region = s
                .region_volumes
                .iter()
                .find(|r| r.id == w.region)
                .map_or(format!("region {}", w.region), |r| r.name.clone());
            let why = match w.surface_vertices {
                4 => "all four of its vertices are on surfaces, which only slide along their sheets and junction curves (or are held where curves meet), and no slide within the volume budget, flip or reassignment was better",
                3 => "three of its vertices are on surfaces and no place of the fourth in its star, no slide within the volume budget and no flip was better",
                _ => "no flip or vertex move around it was better",
            };
            outln!(
                out,
                "  worst tet {} in {region} at ({:.3}, {:.3}, {:.3}) mm: {:.2}..{:.2} deg; {why} (worst {} listed in the JSON summary)",
                w.tet,
                w.centroid_mm[0],
                w.centroid_mm[1],
                w.centroid_mm[2],
                w.min_dihedral_deg,
                w.max_dihedral_deg,
                q.worst.len()
            );
        }
    }
    outln!(
        out,
        "volume: mesh {:.1} mm^3, fitted sample {:.1} mm^3 ({:+.2} %), aggregate fraction {:.3} (labels {:.3})",
        s.mesh_volume_mm3,
        s.sample_volume_mm3,
        100.0 * (s.mesh_volume_mm3 / s.sample_volume_mm3 - 1.0),
        s.aggregate_volume_fraction,
        s.label_aggregate_volume_fraction
    );
    let e = &s.particle_volume_errors;
    outln!(
        out,
        "particle volumes against their voxels: median {:.3} %, 90 % within {:.3} %, worst {:.3} % (region {})",
        100.0 * e.median,
        100.0 * e.p90,
        100.0 * e.worst,
        e.worst_region
    );
    for r in s.region_volumes.iter().take(6) {
        outln!(
            out,
            "  {:<14} {:>10.2} mm^3 (voxels {:.2})",
            r.name,
            r.mesh_volume_mm3,
            r.voxel_volume_mm3
        );
    }
    if s.region_volumes.len() > 6 {
        outln!(
            out,
            "  ... {} more regions in the JSON summary",
            s.region_volumes.len() - 6
        );
    }
    let times: Vec<String> = s
        .timings
        .iter()
        .map(|t| format!("{} {:.2} s", t.stage, t.seconds))
        .collect();
    outln!(out, "time: {} (total {:.1} s)", times.join(", "), seconds);
    print_out(&out);
}

pub fn label(run: &LabelRun, output: &Path) {
    let mut out = String::new();
    let r = &run.report;
    outln!(
        out,
        "sample: {}{}; polarity {:?}{}; aggregate threshold {:.1}",
        r.imaging.sample.describe(),
        fit_note(r),
        r.imaging.polarity,
        inferred(r),
        r.imaging.aggregate_threshold
    );
    out += &imaging_lines(r);
    outln!(
        out,
        "particles: {} labelled, {} fragments reassigned, {} removed by the {:.3} mm sieve, {} kept; aggregate fraction {:.4} ({:.1} s)",
        r.labels.particles_labelled,
        r.labels.islands.fragments,
        r.labels.sieve.particles_removed,
        r.labels.sieve.cutoff_radius_mm,
        run.particles,
        run.aggregate_volume_fraction,
        run.seconds
    );
    if let Some(p) = &r.labels.pores {
        outln!(
            out,
            "pores: {} found, {} below the {:.3} mm pore cutoff left as matrix, {} kept as labels {}.. ({:.3} mm^3)",
            p.found,
            p.removed,
            p.cutoff_radius_mm,
            p.kept,
            p.first_label,
            p.volume_mm3
        );
    }
    outln!(
        out,
        "wrote {} and its .csv, .json, _sieve.csv/.svg, _histogram.csv/.svg",
        output.display()
    );
    print_out(&out);
}

pub fn surface(run: &SurfaceRun, stl_dir: Option<&Path>) {
    let (report, check, options) = (&run.report, &run.check, &run.options);
    let s = &report.smoothing;
    let mut out = String::new();
    outln!(
        out,
        "surface: {} vertices, {} triangles, {} junction curves; {:?} x{}, largest move {:.2} voxel, particle volumes within {:.3} %, {} vertices backed off",
        report.vertices,
        report.triangles,
        report.junction_curves,
        options.smoothing,
        options.iterations,
        s.max_displacement_vox,
        100.0 * s.max_particle_volume_error,
        s.backed_off_vertices
    );
    let needles: usize = report.particles.iter().map(|p| p.needles).sum();
    let worst = report
        .particles
        .iter()
        .map(|p| p.min_angle_deg)
        .fold(180.0, f64::min);
    outln!(
        out,
        "particles: {} closed surfaces, smallest angle {:.1} deg, {} triangles below 5 deg (per particle in the JSON)",
        report.particles.len(),
        worst,
        needles
    );
    if let Some(r) = &report.remesh {
        match &r.failed {
            None => outln!(
                out,
                "remeshing: {} -> {} triangles, {} ({} of {} patches kept smoothed), particle volumes within {:.3} %",
                r.triangles_before,
                r.triangles_after,
                remesh_sizes(r),
                r.patches_kept_smoothed,
                r.patches,
                100.0 * r.max_particle_volume_error
            ),
            Some(why) => outln!(out, "remeshing not applied: {why}"),
        }
    }
    outln!(
        out,
        "check: open regions {}, {} degenerate, {} duplicated, {} intersecting pairs ({:.1} s)",
        check.open_regions.len(),
        check.degenerate_triangles,
        check.duplicated_triangles,
        check.self_intersections,
        run.seconds
    );
    outln!(out, "wrote {}", paths(&run.written));
    if let Some(dir) = stl_dir {
        outln!(
            out,
            "wrote {} particle STL files to {}",
            run.stls.len(),
            dir.display()
        );
    }
    print_out(&out);
}

pub fn info(i: &ScanInfo) {
    let mut out = String::new();
    let [nz, ny, nx] = i.shape;
    outln!(out, "{}: {}", i.path.display(), i.format);
    outln!(
        out,
        "shape (z, y, x): {nz} x {ny} x {nx} = {} voxels, {}",
        nz * ny * nx,
        i.dtype
    );
    match i.voxel_size {
        Some(v) => outln!(
            out,
            "voxel size (x, y, z): {:.6} x {:.6} x {:.6} mm (from the file)",
            v[0],
            v[1],
            v[2]
        ),
        None => outln!(
            out,
            "voxel size: unknown (not in the file); pass --voxel-size MM to the other commands"
        ),
    }
    outln!(
        out,
        "memory: {:.1} MB as stored, {:.1} MB as f32",
        i.bytes_stored as f64 / 1e6,
        (nz * ny * nx * 4) as f64 / 1e6
    );
    outln!(out, "min {}, max {}, mean {:.4}", i.min, i.max, i.mean);
    let pct: Vec<String> = i
        .percentiles
        .iter()
        .map(|(p, v)| format!("p{p} {v}"))
        .collect();
    outln!(out, "percentiles: {}", pct.join(", "));
    let h = &i.histogram;
    let max = *h.counts.iter().max().unwrap_or(&1) as f64;
    for (k, &c) in h.counts.iter().enumerate() {
        let lo = h.lo + (h.hi - h.lo) * k as f64 / h.counts.len() as f64;
        let bar = "#".repeat(((c as f64 / max) * 50.0).round() as usize);
        outln!(out, "{lo:>12.3} | {bar} {c}");
    }
    if i.non_finite > 0 {
        outln!(out, "warning: {} voxels are NaN or infinite", i.non_finite);
    }
    print_out(&out);
}

/// `compare`: the two meshes side by side, then how their particles and interfaces
/// agree.
pub fn compare(c: &Comparison, a: &Path, b: &Path, json: Option<&Path>) {
    let mut out = String::new();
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
    outln!(out, "");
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
    if let Some(path) = json {
        outln!(out, "wrote {}", path.display());
    }
    print_out(&out);
}

/// The remeshing's edge length, or its graded sizes.
fn remesh_sizes(r: &tomomesh::surface::RemeshReport) -> String {
    match &r.sizing {
        Some(z) => format!(
            "graded sizes {:.3}..{:.3} mm (median {:.3})",
            z.smallest_mm, z.largest_mm, z.median_mm
        ),
        None => format!("{:.3} mm edges", r.used_edge_length_mm),
    }
}
