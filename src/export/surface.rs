//! Surface complex writers: the whole complex as binary PLY with the label pair and
//! tag of every face, and every particle as a closed binary STL.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::model::mesh_math::signed_volume;
use crate::model::{SurfaceComplex, SurfaceTriangle, TagTable, TetMesh, OUTSIDE_LABEL};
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
    TagTable::new(&labels, &tags).with_pores(complex.first_pore_label)
}

/// Binary little-endian PLY: `double x y z` per vertex; per face the vertex list,
/// `int inside`, `int outside` (labels; the normal points from inside to outside),
/// `int tag` (the face's group in [`TagTable`]: `top` for every face on the top
/// plane) and `int patch` (its own tag: `particle_<l>_cut_top` for a particle's
/// face there); names in the header comments.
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
            "property int inside\nproperty int outside\nproperty int tag\nproperty int patch"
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
            let group = tags.group_of(id);
            for value in [t.inside as i32, t.outside as i32, group as i32, id as i32] {
                w.write_all(&value.to_le_bytes())?;
            }
        }
        Ok(())
    })
}

/// The boundary and interface faces of a tet mesh as a surface complex: each face
/// with the regions on its two sides (the normal from `inside` to `outside`) and
/// its tag; only the vertices the faces use.
pub fn mesh_surface(mesh: &TetMesh) -> Result<SurfaceComplex> {
    let sides = super::sides::face_sides(mesh);
    let mut index = vec![u32::MAX; mesh.points.len()];
    let mut vertices = Vec::new();
    let mut triangles = Vec::with_capacity(mesh.faces.len());
    for (f, face) in mesh.faces.iter().enumerate() {
        let tag = mesh.tags.face_tag(mesh.face_tag[f]).ok_or_else(|| {
            Error::internal(format!(
                "face tag id {} is not in the table",
                mesh.face_tag[f]
            ))
        })?;
        let first = sides[f]
            .first()
            .ok_or_else(|| Error::internal(format!("face {f} belongs to no tet")))?;
        let tet = mesh.tets[first.tet];
        let apex = *tet
            .iter()
            .find(|v| !face.contains(v))
            .expect("a tet has a fourth vertex");
        let [a, b, c] = face.map(|v| mesh.points[v as usize]);
        // The normal points to the apex: that tet is outside.
        let toward = signed_volume(a, b, c, mesh.points[apex as usize]) > 0.0;
        let near = mesh.tet_region[first.tet];
        let far = sides[f]
            .get(1)
            .map_or(OUTSIDE_LABEL, |s| mesh.tet_region[s.tet]);
        let (inside, outside) = if toward { (far, near) } else { (near, far) };
        let vertices_of = face.map(|v| {
            if index[v as usize] == u32::MAX {
                index[v as usize] = vertices.len() as u32;
                vertices.push(mesh.points[v as usize]);
            }
            index[v as usize]
        });
        triangles.push(SurfaceTriangle {
            vertices: vertices_of,
            inside,
            outside,
            tag,
        });
    }
    Ok(SurfaceComplex {
        vertices,
        triangles,
        ..SurfaceComplex::default()
    })
}

/// Writes `dir/particle_<label>.stl` for every particle (not the pores), each closed
/// and oriented outward (its contact and cut faces included). Returns the files
/// written.
pub fn write_particle_stls(dir: &Path, complex: &SurfaceComplex) -> Result<Vec<PathBuf>> {
    crate::shared::atomic::create_output_dir(dir)?;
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
    let is_pore = |l: usize| complex.first_pore_label.is_some_and(|f| l >= f as usize);
    for (label, tris) in per_label.iter().enumerate().skip(2) {
        if tris.is_empty() || is_pore(label) {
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
