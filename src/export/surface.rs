//! Surface complex writers: the whole complex as binary PLY with the label pair and
//! tag of every face, and every particle as a closed binary STL.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::model::{SurfaceComplex, TagTable, OUTSIDE_LABEL};
use crate::shared::write_atomic;

/// The tag table of a complex: regions are the labels present, faces their tags.
pub fn complex_tags(complex: &SurfaceComplex) -> TagTable {
    let mut labels: Vec<u32> = complex
        .triangles
        .iter()
        .flat_map(|t| [t.inside, t.outside])
        .filter(|&l| l != OUTSIDE_LABEL)
        .collect();
    labels.sort_unstable();
    labels.dedup();
    let tags: Vec<_> = complex.triangles.iter().map(|t| t.tag).collect();
    TagTable::new(&labels, &tags)
}

/// Binary little-endian PLY: `double x y z` per vertex; per face the vertex list,
/// `int inside`, `int outside` (labels; the normal points from inside to outside)
/// and `int tag` (the face tag id of [`TagTable`], names in the header comments).
pub fn write_ply(path: &Path, complex: &SurfaceComplex) -> Result<()> {
    let tags = complex_tags(complex);
    write_atomic(path, |w| {
        writeln!(w, "ply\nformat binary_little_endian 1.0")?;
        writeln!(w, "comment tomomesh surface complex, coordinates in mm")?;
        for (id, name) in &tags.faces {
            writeln!(w, "comment tag {id} {name}")?;
        }
        writeln!(w, "element vertex {}", complex.vertices.len())?;
        writeln!(w, "property double x\nproperty double y\nproperty double z")?;
        writeln!(w, "element face {}", complex.triangles.len())?;
        writeln!(w, "property list uchar int vertex_indices")?;
        writeln!(
            w,
            "property int inside\nproperty int outside\nproperty int tag"
        )?;
        writeln!(w, "end_header")?;
        for p in &complex.vertices {
            for c in p {
                w.write_all(&c.to_le_bytes())?;
            }
        }
        for t in &complex.triangles {
            w.write_all(&[3u8])?;
            for v in t.vertices {
                w.write_all(&(v as i32).to_le_bytes())?;
            }
            let id = tags.face_id(t.tag).expect("every tag is in the table");
            for value in [t.inside as i32, t.outside as i32, id as i32] {
                w.write_all(&value.to_le_bytes())?;
            }
        }
        Ok(())
    })
}

/// Writes `dir/particle_<label>.stl` for every particle, each closed and oriented
/// outward (its contact and cut faces included). Returns the files written.
pub fn write_particle_stls(dir: &Path, complex: &SurfaceComplex) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).map_err(|e| crate::error::Error::output(dir, e))?;
    let max_label = complex
        .triangles
        .iter()
        .map(|t| t.inside)
        .max()
        .unwrap_or(0) as usize;
    // Triangles of every particle, flipped where the particle is on the outside.
    let mut per_label: Vec<Vec<[u32; 3]>> = vec![Vec::new(); max_label + 1];
    for t in &complex.triangles {
        let v = t.vertices;
        per_label[t.inside as usize].push(v);
        per_label[t.outside as usize].push([v[0], v[2], v[1]]);
    }
    let mut written = Vec::new();
    for (label, tris) in per_label.iter().enumerate().skip(2) {
        if tris.is_empty() {
            continue;
        }
        let path = dir.join(format!("particle_{label}.stl"));
        super::dem::write_stl(
            &path,
            &format!("tomomesh particle {label}, mm"),
            &complex.vertices,
            tris,
        )?;
        written.push(path);
    }
    Ok(written)
}
