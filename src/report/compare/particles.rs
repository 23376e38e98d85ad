//! The particles of each mesh: its regions, or the face-connected pieces of a single
//! aggregate region; their volumes and centroids, and their cells on the common grid.

use super::*;

/// The particles of a mesh: per tet its particle (`None`: matrix).
pub(super) struct Particles {
    pub(super) matrix_region: u32,
    pub(super) from_components: bool,
    pub(super) of_tet: Vec<Option<u32>>,
    /// Region and piece of each particle.
    pub(super) keys: Vec<(u32, u32)>,
    pub(super) volume: Vec<f64>,
    pub(super) centroid: Vec<[f64; 3]>,
}

fn tet_points(mesh: &TetMesh, t: usize) -> [[f64; 3]; 4] {
    mesh.tets[t].map(|v| mesh.points[v as usize])
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        parent[i as usize] = parent[parent[i as usize] as usize];
        i = parent[i as usize];
    }
    i
}

/// Tet faces as sorted vertex triples, with the tets that share them (one or two).
pub(super) type FaceSides = HashMap<[u32; 3], (u32, u32)>;

/// The [`FaceSides`] of a mesh.
pub(super) fn face_map(mesh: &TetMesh) -> FaceSides {
    let mut faces: FaceSides = HashMap::with_capacity(mesh.tets.len() * 2);
    for (t, tet) in mesh.tets.iter().enumerate() {
        for skip in 0..4 {
            let mut f = [0u32; 3];
            let mut k = 0;
            for (i, &v) in tet.iter().enumerate() {
                if i != skip {
                    f[k] = v;
                    k += 1;
                }
            }
            f.sort_unstable();
            faces
                .entry(f)
                .and_modify(|e| e.1 = t as u32)
                .or_insert((t as u32, u32::MAX));
        }
    }
    faces
}

pub(super) fn find_particles(mesh: &TetMesh, split: ParticleSplit, faces: &FaceSides) -> Particles {
    let mut region_volume: HashMap<u32, f64> = HashMap::new();
    for (t, &r) in mesh.tet_region.iter().enumerate() {
        *region_volume.entry(r).or_default() += mesh.tet_volume(t);
    }
    let named = mesh
        .tags
        .regions
        .iter()
        .find(|(_, n)| n.eq_ignore_ascii_case("matrix"))
        .map(|(id, _)| *id)
        .filter(|id| region_volume.contains_key(id));
    let matrix_region = named.unwrap_or_else(|| {
        let mut v: Vec<(u32, f64)> = region_volume.iter().map(|(&r, &v)| (r, v)).collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        v[0].0
    });
    let from_components = match split {
        ParticleSplit::Components => true,
        ParticleSplit::Regions => false,
        ParticleSplit::Auto => region_volume.len() <= 2,
    };
    // Union-find over tets joined across faces inside one region.
    let mut piece_root: Vec<u32> = (0..mesh.tets.len() as u32).collect();
    if from_components {
        let mut pairs: Vec<(u32, u32)> = faces
            .values()
            .filter(|&&(a, b)| {
                b != u32::MAX && mesh.tet_region[a as usize] == mesh.tet_region[b as usize]
            })
            .copied()
            .collect();
        pairs.sort_unstable();
        for (a, b) in pairs {
            let (ra, rb) = (find(&mut piece_root, a), find(&mut piece_root, b));
            let (lo, hi) = (ra.min(rb), ra.max(rb));
            piece_root[hi as usize] = lo;
        }
    }
    // Particles numbered by region, then by first tet of the piece.
    let mut key_of_tet: Vec<Option<(u32, u32)>> = vec![None; mesh.tets.len()];
    let mut pieces_per_region: HashMap<u32, HashMap<u32, u32>> = HashMap::new();
    for (t, key) in key_of_tet.iter_mut().enumerate() {
        let region = mesh.tet_region[t];
        if region == matrix_region {
            continue;
        }
        let root = if from_components {
            find(&mut piece_root, t as u32)
        } else {
            0
        };
        let pieces = pieces_per_region.entry(region).or_default();
        let next = pieces.len() as u32;
        let piece = *pieces.entry(root).or_insert(next);
        *key = Some((region, piece));
    }
    let mut keys: Vec<(u32, u32)> = key_of_tet.iter().flatten().copied().collect();
    keys.sort_unstable();
    keys.dedup();
    let index: HashMap<(u32, u32), u32> = keys
        .iter()
        .enumerate()
        .map(|(i, &k)| (k, i as u32))
        .collect();
    let of_tet: Vec<Option<u32>> = key_of_tet.iter().map(|k| k.map(|k| index[&k])).collect();
    let mut volume = vec![0.0; keys.len()];
    let mut moment = vec![[0.0; 3]; keys.len()];
    for (t, p) in of_tet.iter().enumerate() {
        if let Some(p) = *p {
            let v = mesh.tet_volume(t);
            let pts = tet_points(mesh, t);
            volume[p as usize] += v;
            for k in 0..3 {
                moment[p as usize][k] += v * (pts[0][k] + pts[1][k] + pts[2][k] + pts[3][k]) / 4.0;
            }
        }
    }
    let centroid = moment
        .iter()
        .zip(&volume)
        .map(|(m, &v)| if v > 0.0 { m.map(|c| c / v) } else { [0.0; 3] })
        .collect();
    Particles {
        matrix_region,
        from_components,
        of_tet,
        keys,
        volume,
        centroid,
    }
}

/// Per cell of `grid`: 0 outside the mesh, 1 matrix, `2 + p` particle `p`. Tets
/// are rasterised in parallel and written in tet order, so the result does not
/// depend on the thread count.
pub(super) fn rasterise(grid: &CellGrid, mesh: &TetMesh, particles: &Particles) -> Vec<u32> {
    let cells_of: Vec<Vec<usize>> = (0..mesh.tets.len())
        .into_par_iter()
        .map(|t| grid.tet_cells(tet_points(mesh, t)))
        .collect();
    let mut values = vec![0u32; grid.len()];
    for (t, cells) in cells_of.iter().enumerate() {
        let value = particles.of_tet[t].map_or(1, |p| p + 2);
        for &c in cells {
            values[c] = value;
        }
    }
    values
}

pub(super) fn side(mesh: &TetMesh, particles: &Particles) -> MeshSide {
    let shapes: Vec<(f64, f64)> = (0..mesh.tets.len())
        .into_par_iter()
        .map(|t| dihedral_range(tet_points(mesh, t)))
        .collect();
    let mut histogram = vec![0usize; DIHEDRAL_BINS.len()];
    for (lo, _) in &shapes {
        let bin = DIHEDRAL_BINS
            .iter()
            .rposition(|&edge| *lo >= edge)
            .unwrap_or(0);
        histogram[bin] += 1;
    }
    let volume: f64 = (0..mesh.tets.len()).map(|t| mesh.tet_volume(t)).sum();
    let particle_volume: f64 = particles.volume.iter().sum();
    let mut regions = mesh.tet_region.clone();
    regions.sort_unstable();
    regions.dedup();
    let (bbox_min_mm, bbox_max_mm) = bounding_box(&mesh.points);
    MeshSide {
        bbox_min_mm,
        bbox_max_mm,
        nodes: mesh.points.len(),
        tets: mesh.tets.len(),
        regions: regions.len(),
        matrix_region: particles.matrix_region,
        matrix_region_name: mesh.tags.region_name(particles.matrix_region).map_or_else(
            || format!("region_{}", particles.matrix_region),
            str::to_string,
        ),
        particles_from_components: particles.from_components,
        particles: particles.keys.len(),
        volume_mm3: volume,
        aggregate_fraction: if volume > 0.0 {
            particle_volume / volume
        } else {
            0.0
        },
        min_dihedral_deg: shapes.iter().map(|s| s.0).fold(f64::INFINITY, f64::min),
        max_dihedral_deg: shapes.iter().map(|s| s.1).fold(0.0, f64::max),
        min_dihedral_histogram: histogram,
    }
}
