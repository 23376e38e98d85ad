//! DEM outputs: per particle its equivalent-volume sphere and inertia (CSV), the
//! spheres as a LIGGGHTS `read_data` file, and each particle's closed surface as STL,
//! all from the tets (so they hold for any mesher).

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::model::mesh_math::{cross, dot, sub};
use crate::model::{TetMesh, MATRIX_LABEL};
use crate::shared::measures::{equivalent_radius, symmetric_eigen};
use crate::shared::write_atomic;

/// Density written for every sphere of the LIGGGHTS file (kg/m^3, a siliceous
/// aggregate); the file's `density` column is where a user sets their own.
pub const DEM_DENSITY_KG_M3: f64 = 2650.0;

/// One particle's mass properties per unit density (lengths in mm).
#[derive(Debug, Clone)]
pub struct ParticleInertia {
    pub region: u32,
    pub volume_mm3: f64,
    pub centroid: [f64; 3],
    /// Of the volume about the centroid (mm^5): `[xx, yy, zz, xy, yz, xz]`.
    pub inertia: [f64; 6],
    /// Principal moments, ascending, and their unit axes (right-handed).
    pub principal: [f64; 3],
    pub axes: [[f64; 3]; 3],
}

/// The particle region ids of `mesh` (the matrix and pores left out), ascending.
fn particle_regions(mesh: &TetMesh) -> Vec<u32> {
    let mut ids: Vec<u32> = mesh
        .tet_region
        .iter()
        .copied()
        .filter(|&r| r != MATRIX_LABEL && !mesh.tags.is_pore(r))
        .collect();
    ids.sort_unstable();
    ids.dedup();
    ids
}

/// Mass properties of every particle region of `mesh` (the matrix left out), by
/// region id.
pub fn particle_inertia(mesh: &TetMesh) -> Vec<ParticleInertia> {
    let ids = particle_regions(mesh);
    let slot = |r: u32| ids.binary_search(&r).ok();
    let mut volume = vec![0.0; ids.len()];
    let mut moment = vec![[0.0; 3]; ids.len()];
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        if let Some(i) = slot(r) {
            let v = mesh.tet_volume(t);
            let p = mesh.tets[t].map(|k| mesh.points[k as usize]);
            volume[i] += v;
            for k in 0..3 {
                moment[i][k] += v * (p[0][k] + p[1][k] + p[2][k] + p[3][k]) / 4.0;
            }
        }
    }
    let centroid: Vec<[f64; 3]> = moment
        .iter()
        .zip(&volume)
        .map(|(m, &v)| m.map(|c| c / v.max(f64::MIN_POSITIVE)))
        .collect();
    // Second moments about each centroid: a tet's is V/20 (sum p p^T + s s^T).
    let mut second = vec![[[0.0; 3]; 3]; ids.len()];
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        if let Some(i) = slot(r) {
            let v = mesh.tet_volume(t);
            let p = mesh.tets[t].map(|k| sub(mesh.points[k as usize], centroid[i]));
            let s = [0, 1, 2].map(|k| p.iter().map(|q| q[k]).sum::<f64>());
            for a in 0..3 {
                for b in 0..3 {
                    let pp: f64 = p.iter().map(|q| q[a] * q[b]).sum();
                    second[i][a][b] += v / 20.0 * (pp + s[a] * s[b]);
                }
            }
        }
    }
    ids.iter()
        .enumerate()
        .map(|(i, &region)| {
            let m = second[i];
            let trace = m[0][0] + m[1][1] + m[2][2];
            let mut tensor = [[0.0; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    tensor[a][b] = if a == b { trace } else { 0.0 } - m[a][b];
                }
            }
            let (principal, axes) = symmetric_eigen(tensor);
            ParticleInertia {
                region,
                volume_mm3: volume[i],
                centroid: centroid[i],
                inertia: [
                    tensor[0][0],
                    tensor[1][1],
                    tensor[2][2],
                    tensor[0][1],
                    tensor[1][2],
                    tensor[0][2],
                ],
                principal,
                axes,
            }
        })
        .collect()
}

/// Where [`write_dem`] puts the LIGGGHTS file for the CSV at `path`.
pub fn liggghts_path(path: &Path) -> PathBuf {
    path.with_extension("data")
}

/// Writes `path` (CSV, mm): per particle region its volume, equivalent-volume
/// sphere (centre = centroid, radius), inertia tensor per unit density about the
/// centroid (mm^5) and principal moments and axes; and [`liggghts_path`]: the
/// spheres as a LIGGGHTS `read_data` file (`atom_style sphere`, SI units: metres,
/// kg/m^3 at [`DEM_DENSITY_KG_M3`]), the box the mesh's bounding box.
pub fn write_dem(path: &Path, mesh: &TetMesh) -> Result<()> {
    let particles = particle_inertia(mesh);
    if particles.is_empty() {
        return Err(Error::parameter(
            "the mesh has no particle, so there are no spheres to write",
            "drop `dem` from the formats, or lower `labelling.sieve_radius_mm`",
        ));
    }
    let data_path = liggghts_path(path);
    write_atomic(&data_path, |w| {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in &mesh.points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        let m = |mm: f64| mm * 1e-3;
        writeln!(
            w,
            "LIGGGHTS data file from tomomesh: equivalent-volume spheres of {} particles (SI units)\n",
            particles.len()
        )?;
        writeln!(w, "{} atoms\n1 atom types\n", particles.len())?;
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            writeln!(w, "{:.9e} {:.9e} {axis}lo {axis}hi", m(lo[k]), m(hi[k]))?;
        }
        writeln!(w, "\nAtoms\n")?;
        for (i, p) in particles.iter().enumerate() {
            // atom_style sphere: id type diameter density x y z
            writeln!(
                w,
                "{} 1 {:.9e} {DEM_DENSITY_KG_M3} {:.9e} {:.9e} {:.9e}",
                i + 1,
                m(2.0 * equivalent_radius(p.volume_mm3)),
                m(p.centroid[0]),
                m(p.centroid[1]),
                m(p.centroid[2])
            )?;
        }
        Ok(())
    })?;
    write_atomic(path, |w| {
        writeln!(
            w,
            "region,name,volume_mm3,radius_mm,x_mm,y_mm,z_mm,\
             ixx_mm5,iyy_mm5,izz_mm5,ixy_mm5,iyz_mm5,ixz_mm5,\
             i1_mm5,i2_mm5,i3_mm5,\
             axis1_x,axis1_y,axis1_z,axis2_x,axis2_y,axis2_z,axis3_x,axis3_y,axis3_z"
        )?;
        for p in &particles {
            let name = mesh
                .tags
                .region_name(p.region)
                .map_or_else(|| format!("particle_{}", p.region), str::to_string);
            let mut row = format!(
                "{},{name},{:.9e},{:.9e}",
                p.region,
                p.volume_mm3,
                equivalent_radius(p.volume_mm3)
            );
            for v in p
                .centroid
                .iter()
                .chain(&p.inertia)
                .chain(&p.principal)
                .chain(p.axes.iter().flatten())
            {
                row.push_str(&format!(",{v:.9e}"));
            }
            writeln!(w, "{row}")?;
        }
        Ok(())
    })
    .inspect_err(|_| {
        let _ = std::fs::remove_file(&data_path);
    })
}

/// Writes `dir/particle_<l>.stl` for every particle region of the mesh (not the
/// pores): the faces
/// of its tets not shared with another of its tets, oriented outward: closed and
/// consistently oriented (where a particle touches itself along an edge, that edge
/// has four triangles). Returns the files written.
pub fn write_region_stls(dir: &Path, mesh: &TetMesh) -> Result<Vec<PathBuf>> {
    use std::collections::HashMap;
    crate::shared::atomic::create_output_dir(dir)?;
    // Faces of each particle region: a face met twice inside a region is interior.
    let mut faces: HashMap<(u32, [u32; 3]), [u32; 3]> = HashMap::new();
    for (tet, &region) in mesh.tets.iter().zip(&mesh.tet_region) {
        if region == MATRIX_LABEL || mesh.tags.is_pore(region) {
            continue;
        }
        let [a, b, c, d] = *tet;
        // Outward for a positively oriented tet.
        for f in [[b, c, d], [a, d, c], [a, b, d], [a, c, b]] {
            let mut key = f;
            key.sort_unstable();
            if faces.remove(&(region, key)).is_none() {
                faces.insert((region, key), f);
            }
        }
    }
    let mut per_region: Vec<(u32, [u32; 3], [u32; 3])> =
        faces.into_iter().map(|((r, k), f)| (r, k, f)).collect();
    per_region.sort_unstable();
    let mut written = Vec::new();
    for chunk in per_region.chunk_by(|x, y| x.0 == y.0) {
        let region = chunk[0].0;
        let tris: Vec<[u32; 3]> = chunk.iter().map(|x| x.2).collect();
        let path = dir.join(format!("particle_{region}.stl"));
        write_stl(
            &path,
            &format!("tomomesh particle {region}, mm"),
            &mesh.points,
            &tris,
        )?;
        written.push(path);
    }
    Ok(written)
}

/// Binary STL of `tris` over `points`, through a temporary file.
pub(super) fn write_stl(
    path: &Path,
    title: &str,
    points: &[[f64; 3]],
    tris: &[[u32; 3]],
) -> Result<()> {
    write_atomic(path, |w| {
        let mut header = [0u8; 80];
        let n = title.len().min(80);
        header[..n].copy_from_slice(&title.as_bytes()[..n]);
        w.write_all(&header)?;
        w.write_all(&(tris.len() as u32).to_le_bytes())?;
        for tri in tris {
            let [a, b, c] = tri.map(|v| points[v as usize]);
            let n = cross(sub(b, a), sub(c, a));
            let len = dot(n, n).sqrt().max(f64::MIN_POSITIVE);
            for value in n.map(|c| c / len).iter().chain(&a).chain(&b).chain(&c) {
                w.write_all(&(*value as f32).to_le_bytes())?;
            }
            w.write_all(&[0u8; 2])?;
        }
        Ok(())
    })
}

/// A multi-sphere (clump) approximation of one particle.
#[derive(Debug, Clone)]
pub struct Clump {
    pub region: u32,
    /// Centre (mm) and radius (mm) of each sphere, largest first.
    pub spheres: Vec<([f64; 3], f64)>,
    /// (union of the spheres - particle) / particle, by volume on the fitting grid.
    pub volume_error: f64,
}

/// Cells across a particle's equivalent diameter on the grid clumps are fitted on.
const CLUMP_CELLS_PER_DIAMETER: f64 = 24.0;

/// Clumps of every particle region: spheres inscribed in the particle, each centred
/// on the particle cell farthest inside among those no sphere covers yet (the
/// Euclidean-map method), until `coverage` of the particle's cells are covered or
/// `max_spheres` are placed. On a grid of about 24 cells per equivalent diameter.
pub fn particle_clumps(mesh: &TetMesh, max_spheres: usize, coverage: f64) -> Vec<Clump> {
    use rayon::prelude::*;

    let ids = particle_regions(mesh);
    let mut tets_of: Vec<Vec<usize>> = vec![Vec::new(); ids.len()];
    for (t, r) in mesh.tet_region.iter().enumerate() {
        if let Ok(i) = ids.binary_search(r) {
            tets_of[i].push(t);
        }
    }
    ids.par_iter()
        .zip(&tets_of)
        .map(|(&region, tets)| clump(mesh, region, tets, max_spheres, coverage))
        .collect()
}

fn clump(mesh: &TetMesh, region: u32, tets: &[usize], max_spheres: usize, coverage: f64) -> Clump {
    use crate::shared::edt::distance_transform;
    use crate::shared::raster::CellGrid;
    use ndarray::Array3;

    let volume: f64 = tets.iter().map(|&t| mesh.tet_volume(t)).sum();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for &t in tets {
        for v in mesh.tets[t] {
            let p = mesh.points[v as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    let step = 2.0 * equivalent_radius(volume) / CLUMP_CELLS_PER_DIAMETER;
    // One empty cell around the particle, so the distance map sees its boundary.
    let min = lo.map(|c| c - step);
    let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / step).ceil() as usize + 2);
    let grid = CellGrid { min, step, dims };
    let [nx, ny, nz] = dims;
    let mut inside = Array3::from_elem((nz, ny, nx), false);
    for &t in tets {
        let p = mesh.tets[t].map(|v| mesh.points[v as usize]);
        for c in grid.tet_cells(p) {
            inside[[c / (nx * ny), (c / nx) % ny, c % nx]] = true;
        }
    }
    let cells = inside.iter().filter(|&&b| b).count();
    // Distance from a cell centre to the nearest outside centre, less half a cell:
    // the sphere then stays inside the particle's cells.
    let distance = distance_transform(&inside, [step; 3]);
    let mut covered = Array3::from_elem((nz, ny, nx), false);
    let mut covered_inside = 0usize;
    let mut spheres = Vec::new();
    while spheres.len() < max_spheres && (covered_inside as f64) < coverage * cells as f64 {
        // The uncovered particle cell farthest inside (ties: the first in raster order).
        let mut best: Option<([usize; 3], f32)> = None;
        for ((z, y, x), &d) in distance.indexed_iter() {
            if d > 0.0 && !covered[[z, y, x]] && best.is_none_or(|(_, b)| d > b) {
                best = Some(([z, y, x], d));
            }
        }
        let Some(([z, y, x], d)) = best else { break };
        let radius = (f64::from(d) - 0.5 * step).max(0.5 * step);
        let centre = grid.centre([x, y, z]);
        let reach = (radius / step).ceil() as isize + 1;
        for dz in -reach..=reach {
            for dy in -reach..=reach {
                for dx in -reach..=reach {
                    let (cz, cy, cx) = (z as isize + dz, y as isize + dy, x as isize + dx);
                    if cz < 0
                        || cy < 0
                        || cx < 0
                        || cz >= nz as isize
                        || cy >= ny as isize
                        || cx >= nx as isize
                    {
                        continue;
                    }
                    let (cz, cy, cx) = (cz as usize, cy as usize, cx as usize);
                    let q = grid.centre([cx, cy, cz]);
                    let d2: f64 = (0..3).map(|k| (q[k] - centre[k]).powi(2)).sum();
                    if d2 <= radius * radius && !covered[[cz, cy, cx]] {
                        covered[[cz, cy, cx]] = true;
                        if inside[[cz, cy, cx]] {
                            covered_inside += 1;
                        }
                    }
                }
            }
        }
        spheres.push((centre, radius));
    }
    let union_cells = covered.iter().filter(|&&b| b).count();
    Clump {
        region,
        spheres,
        volume_error: union_cells as f64 / cells.max(1) as f64 - 1.0,
    }
}

/// Where [`write_clumps`] writes for the spheres CSV at `path`: `<stem>` with
/// `_clumps.csv` in place of `_spheres.csv`.
pub fn clumps_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().replace("_spheres.csv", "_clumps.csv"))
        .unwrap_or_else(|| "clumps.csv".into());
    path.with_file_name(if name.ends_with("_clumps.csv") {
        name
    } else {
        format!("{name}_clumps.csv")
    })
}

/// Writes the clumps as CSV (mm): per sphere its particle region, index, centre and
/// radius, with the particle's sphere count and stated volume error.
pub fn write_clumps(path: &Path, clumps: &[Clump]) -> Result<()> {
    write_atomic(path, |w| {
        writeln!(
            w,
            "region,sphere,x_mm,y_mm,z_mm,radius_mm,spheres,volume_error"
        )?;
        for c in clumps {
            for (i, (p, r)) in c.spheres.iter().enumerate() {
                writeln!(
                    w,
                    "{},{i},{:.9e},{:.9e},{:.9e},{r:.9e},{},{:.6}",
                    c.region,
                    p[0],
                    p[1],
                    p[2],
                    c.spheres.len(),
                    c.volume_error
                )?;
            }
        }
        Ok(())
    })
}
