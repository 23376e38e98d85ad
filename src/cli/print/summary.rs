//! The whole mesh run in a few lines, and the surface stage alone.

use std::collections::BTreeMap;
use std::path::Path;

use tomomesh::labelling::PoreMode;
use tomomesh::pipeline::{MeshRun, MeshSummary, SurfaceRun};
use tomomesh::surface::{BodyTopology, ContactReport, Smoothing};

use super::imaging::{fit_note, imaging_lines, inferred};
use super::{paths, print_out};

pub fn mesh(run: &MeshRun) {
    summary(&run.summary, run.seconds);
    print_out(&format!("wrote {}\n", paths(&run.written)));
}

fn summary(s: &MeshSummary, seconds: f64) {
    let out = [
        labelling_lines(s),
        surface_line(s),
        mesh_lines(s),
        quality_lines(s),
        itz_line(s),
        volume_lines(s, seconds),
    ]
    .concat();
    print_out(&out);
}

/// The sample, the phases, the particles and the pores.
fn labelling_lines(s: &MeshSummary) -> String {
    let mut out = String::new();
    let l = &s.labelling;
    outln!(
        out,
        "sample: {}{}; polarity {:?}{}; thresholds air {}, aggregate {:.1}",
        l.imaging.sample.describe(),
        fit_note(l),
        l.imaging.polarity,
        inferred(l),
        l.imaging
            .air_threshold
            .map_or("none".to_string(), |t| format!("{t:.1}")),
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
    out
}

/// The surface stage.
fn surface_line(s: &MeshSummary) -> String {
    let mut out = String::new();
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
    out += &topology_line(
        s.region_bodies.iter().map(|b| (b.region, &b.topology)),
        &ss.contacts,
        "in the mesh",
    );
    out
}

/// The particles' and pores' boundaries as bodies (one closed manifold each, and
/// its genus), in the surfaces or the mesh, and the voxel contacts resolved to
/// make them so.
fn topology_line<'a>(
    bodies: impl Iterator<Item = (u32, &'a BodyTopology)>,
    contacts: &ContactReport,
    of: &str,
) -> String {
    let mut out = String::new();
    let mut genus = BTreeMap::<u32, usize>::new();
    let mut not_one_body = Vec::new();
    let mut regions = 0;
    for (label, topology) in bodies {
        regions += 1;
        match topology.genus {
            Some(g) if topology.bodies == 1 => *genus.entry(g).or_default() += 1,
            _ => not_one_body.push(label),
        }
    }
    let genus = genus
        .iter()
        .map(|(g, n)| format!("genus {g}: {n}"))
        .collect::<Vec<_>>()
        .join(", ");
    let largest = match contacts.largest_change {
        Some((label, before, change)) => {
            format!(" (largest: region {label}, {change:+} of {before})")
        }
        None => String::new(),
    };
    outln!(
        out,
        "bodies: {} of {} particles and pores one closed manifold {} ({}); {} voxel contacts and {} pits resolved, +{}/-{} voxels{}",
        regions - not_one_body.len(),
        regions,
        of,
        if genus.is_empty() { "none".to_string() } else { genus },
        contacts.contacts,
        contacts.pits_filled,
        contacts.voxels_added,
        contacts.voxels_removed,
        largest
    );
    if !not_one_body.is_empty() {
        outln!(
            out,
            "  warning: regions {:?} are not one closed manifold {} ({} voxel contacts left unresolved; per region in the JSON)",
            not_one_body,
            of,
            contacts.unresolved
        );
    } else if contacts.unresolved > 0 {
        outln!(
            out,
            "  {} voxel contacts left unresolved, none pinching a region {}",
            contacts.unresolved,
            of
        );
    }
    out
}

/// The tetrahedra, the cavities relabelled and the sliver removal.
fn mesh_lines(s: &MeshSummary) -> String {
    let mut out = String::new();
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
            "sliver removal: {} tets of quality below {} deg before, {} after, in {} rounds: {} edges removed, {} split, {} 2-3 flips, {} vertex moves ({} surface vertices slid, farthest {:.3} mm), {} slivers reassigned and {} dropped (largest region volume change {:.3} %)",
            i.tets_below_target_before,
            i.target_deg,
            i.tets_below_target_after,
            i.passes,
            i.edges_removed,
            i.edges_split,
            i.flips_2_3,
            i.vertices_moved,
            i.surface_vertices_moved,
            i.largest_surface_move_mm,
            i.slivers_reassigned,
            i.slivers_dropped,
            100.0 * i.max_region_volume_change
        );
    }
    out
}

/// The ITZ, when there is one: its size, how far its volume is from the
/// thickness times its area, where it thinned, and its tets' angles.
fn itz_line(s: &MeshSummary) -> String {
    let mut out = String::new();
    if let Some(itz) = &s.itz {
        let l = &itz.layer;
        outln!(
            out,
            "itz: {} mm around {} particles, {:.1} mm^2, {:.3} mm^3 ({:+.2} % of thickness x area), thinner at {} and nothing at {} of its {} offsets; {} tets, dihedral {:.2}..{:.2} deg, apart from the quality bound",
            l.thickness_mm,
            l.particles,
            0.5 * (l.inner_area_mm2 + l.outer_area_mm2),
            itz.mesh_volume_mm3,
            100.0 * itz.volume_error,
            l.thinned_offsets,
            l.collapsed_offsets,
            l.offsets,
            itz.tets,
            itz.min_dihedral_deg,
            itz.max_dihedral_deg
        );
    }
    out
}

/// The dihedral angles against the quality bound, and the worst tet when it is missed.
fn quality_lines(s: &MeshSummary) -> String {
    let mut out = String::new();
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
    out
}

/// Mesh and region volumes against the voxels', and the stage times.
fn volume_lines(s: &MeshSummary, seconds: f64) -> String {
    let mut out = String::new();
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
    let read = s.read.map(|r| {
        format!(
            "read {:.2} s ({:.0} MB at {:.0} MB/s)",
            r.seconds, r.megabytes, r.megabytes_per_second
        )
    });
    let times: Vec<String> = read
        .into_iter()
        .chain(
            s.timings
                .iter()
                .map(|t| format!("{} {:.2} s", t.stage, t.seconds)),
        )
        .collect();
    let peak = s
        .timings
        .iter()
        .filter_map(|t| t.peak_mb)
        .fold(None, |m: Option<f64>, p| Some(m.map_or(p, |m| m.max(p))));
    match peak {
        Some(mb) => outln!(
            out,
            "time: {} (total {:.1} s); peak memory {mb:.0} MB",
            times.join(", "),
            seconds
        ),
        None => outln!(out, "time: {} (total {:.1} s)", times.join(", "), seconds),
    }
    out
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
    out += &topology_line(
        report.particles.iter().map(|p| (p.label, &p.topology)),
        &report.contacts,
        "in the surfaces",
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
