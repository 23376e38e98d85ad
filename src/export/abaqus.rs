//! Abaqus / CalculiX input (`.inp`): the mesh part of a deck, for the user's own
//! materials, steps and boundary conditions (`*INCLUDE, INPUT=mesh.inp`).

use std::io::Write;
use std::path::Path;

use crate::error::Result;
use crate::model::TetMesh;
use crate::shared::write_atomic;

use super::nodes::ElementNodes;
use super::sides::face_sides;

/// Writes nodes, `C3D4` elements in one `*ELSET` per region (`matrix`,
/// `particle_<l>`, `pore_<p>`), `*ELSET, ELSET=aggregates` over every particle (and
/// `pores` over every pore region), and for each
/// face tag a `*NSET` of its nodes and an element-based `*SURFACE` of the same name;
/// `top`, `bottom` and `lateral` hold every face on their part of the sample
/// surface, the cut faces of each particle there too (`particle_<l>_cut_top` is a
/// subset of `top`).
/// A surface takes the faces of the tets on one side: the outer boundary's, a
/// particle's for `interface_<l>` (normals point into the matrix), the lower label's
/// for `contact_<a>_<b>`. Node and element numbers are 1-based mesh indices.
/// Second order: `C3D10` elements (mid-side nodes after the corners, in Abaqus's
/// order), face node sets with their mid-side nodes. With cohesive wedges, the
/// nodes are the split mesh's (a face tag's `*NSET` holds the copies of the tets
/// behind it: the lower region's for a face between two) and the wedges follow as
/// `COH3D6` (see [`write_cohesive`]).
pub(super) fn write_abaqus(
    path: &Path,
    mesh: &TetMesh,
    element_nodes: &ElementNodes,
) -> Result<()> {
    let element_type = if element_nodes.quadratic() {
        "C3D10"
    } else {
        "C3D4"
    };
    let sides = face_sides(mesh);
    let mut regions: Vec<u32> = mesh.tet_region.clone();
    regions.sort_unstable();
    regions.dedup();
    let region_name = |id: u32| {
        mesh.tags
            .region_name(id)
            .map_or_else(|| format!("region_{id}"), str::to_string)
    };
    // The faces of every set: its own, and a cut face in its part's set too.
    let mut sets: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (f, &tag) in mesh.face_tag.iter().enumerate() {
        sets.entry(tag).or_default().push(f);
        let group = mesh.tags.group_of(tag);
        if group != tag {
            sets.entry(group).or_default().push(f);
        }
    }
    write_atomic(path, |w| {
        writeln!(w, "*HEADING")?;
        writeln!(
            w,
            "tomomesh mesh: {} nodes, {} {element_type} elements, {} regions, {} face tags (mm)",
            element_nodes.points.len(),
            mesh.tets.len(),
            regions.len(),
            sets.len()
        )?;
        writeln!(w, "*NODE, NSET=all_nodes")?;
        for (i, p) in element_nodes.points.iter().enumerate() {
            // 14 significant digits: CalculiX reads the first 20 characters of a field.
            writeln!(w, "{}, {:.13e}, {:.13e}, {:.13e}", i + 1, p[0], p[1], p[2])?;
        }
        for &region in &regions {
            writeln!(
                w,
                "*ELEMENT, TYPE={element_type}, ELSET={}",
                region_name(region)
            )?;
            for t in 0..mesh.tets.len() {
                if mesh.tet_region[t] == region {
                    write!(w, "{}", t + 1)?;
                    for (k, n) in element_nodes.tet(t).iter().enumerate() {
                        // Eight nodes a line keeps lines under 80 characters; a
                        // trailing comma continues the element on the next line.
                        let sep = if k == 8 { ",\n" } else { ", " };
                        write!(w, "{sep}{}", n + 1)?;
                    }
                    writeln!(w)?;
                }
            }
        }
        write_cohesive(w, mesh, element_nodes)?;
        let (pores, particles): (Vec<u32>, Vec<u32>) = regions
            .iter()
            .copied()
            .filter(|&r| r != crate::model::MATRIX_LABEL)
            .partition(|&r| mesh.tags.is_pore(r));
        for (set, members) in [("aggregates", particles), ("pores", pores)] {
            if !members.is_empty() {
                writeln!(w, "*ELSET, ELSET={set}")?;
                write_list(w, &members.into_iter().map(region_name).collect::<Vec<_>>())?;
            }
        }
        for (&tag, members) in &sets {
            let name = mesh
                .tags
                .face_name(tag)
                .map_or_else(|| format!("face_{tag}"), str::to_string);
            let mut nodes: Vec<u32> = Vec::new();
            let mut faces: Vec<(usize, u8)> = Vec::new();
            for &f in members {
                let side_list = &sides[f];
                nodes.extend_from_slice(element_nodes.face(f));
                // The side the surface's normals point away from.
                let side = side_list
                    .iter()
                    .copied()
                    .filter(|s| mesh.tet_region[s.tet] != crate::model::MATRIX_LABEL)
                    .min_by_key(|s| mesh.tet_region[s.tet])
                    .or_else(|| side_list.first().copied());
                if let Some(s) = side {
                    faces.push((s.tet, s.face));
                }
            }
            nodes.sort_unstable();
            nodes.dedup();
            writeln!(w, "*NSET, NSET={name}")?;
            let labels: Vec<String> = nodes.iter().map(|n| (n + 1).to_string()).collect();
            write_list(w, &labels)?;
            faces.sort_unstable();
            writeln!(w, "*SURFACE, TYPE=ELEMENT, NAME={name}")?;
            for (tet, face) in faces {
                writeln!(w, "{}, S{}", tet + 1, face + 1)?;
            }
        }
        Ok(())
    })
}

/// The cohesive wedges as `COH3D6` elements numbered after the tets, one `*ELSET`
/// `cohesive_<tag>` per face tag and `cohesive` over them all.
fn write_cohesive(
    w: &mut impl Write,
    mesh: &TetMesh,
    element_nodes: &ElementNodes,
) -> std::io::Result<()> {
    let (wedges, tags) = element_nodes.wedges();
    if wedges.is_empty() {
        return Ok(());
    }
    let mut by_tag: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, &tag) in tags.iter().enumerate() {
        by_tag.entry(tag).or_default().push(i);
    }
    let mut sets = Vec::new();
    for (tag, members) in by_tag {
        let set = format!("cohesive_{}", mesh.tags.face_name(tag).unwrap_or("face"));
        writeln!(w, "*ELEMENT, TYPE=COH3D6, ELSET={set}")?;
        for i in members {
            write!(w, "{}", mesh.tets.len() + i + 1)?;
            for n in wedges[i] {
                write!(w, ", {}", n + 1)?;
            }
            writeln!(w)?;
        }
        sets.push(set);
    }
    writeln!(w, "*ELSET, ELSET=cohesive")?;
    write_list(w, &sets)
}

/// Data lines of a set: at most 16 entries and 80 characters per line (Abaqus takes
/// 16 entries, CalculiX 132 characters).
fn write_list(w: &mut impl Write, items: &[String]) -> std::io::Result<()> {
    let mut line = String::new();
    let mut entries = 0;
    for item in items {
        if entries == 16 || (entries > 0 && line.len() + 2 + item.len() > 80) {
            writeln!(w, "{line}")?;
            line.clear();
            entries = 0;
        }
        if entries > 0 {
            line.push_str(", ");
        }
        line.push_str(item);
        entries += 1;
    }
    if entries > 0 {
        writeln!(w, "{line}")?;
    }
    Ok(())
}
