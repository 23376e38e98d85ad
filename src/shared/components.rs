//! Connected components of masks and of label maps (union-find, parallel over
//! slabs, deterministic), and the face neighbours of a voxel.

use ndarray::Array3;
use rayon::prelude::*;

/// Connected components of a mask.
pub struct Components {
    /// 0 where the mask is false, else the component id (1-based, in raster order of
    /// each component's first voxel).
    pub ids: Array3<u32>,
    pub count: u32,
}

/// Which neighbours are connected: sharing a face (6), a face or an edge (18), or
/// any contact (26).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum Connectivity {
    #[default]
    Six,
    Eighteen,
    TwentySix,
}

impl Connectivity {
    /// All neighbour offsets `[dz, dy, dx]`.
    pub fn offsets(self) -> Vec<[i64; 3]> {
        let mut out = Vec::new();
        for dz in -1i64..=1 {
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let n = dz.abs() + dy.abs() + dx.abs();
                    let keep = match self {
                        Connectivity::Six => n == 1,
                        Connectivity::Eighteen => n == 1 || n == 2,
                        Connectivity::TwentySix => n >= 1,
                    };
                    if keep {
                        out.push([dz, dy, dx]);
                    }
                }
            }
        }
        out
    }

    /// The offsets that come earlier in raster order.
    fn backward(self) -> Vec<[i64; 3]> {
        self.offsets()
            .into_iter()
            .filter(|d| (d[0], d[1], d[2]) < (0, 0, 0))
            .collect()
    }
}

/// Components of the voxels where `include(v)` holds, joining neighbours `a`, `b`
/// where `same(a, b)`, by flood fill in raster order. General and simple: the
/// reference for [`connected_components`].
pub fn components_by<T: Copy>(
    values: &Array3<T>,
    connectivity: Connectivity,
    include: impl Fn(T) -> bool,
    same: impl Fn(T, T) -> bool,
) -> Components {
    let (nz, ny, nx) = values.dim();
    let offsets = connectivity.offsets();
    let mut ids = Array3::<u32>::zeros((nz, ny, nx));
    let mut count = 0u32;
    let mut stack: Vec<[usize; 3]> = Vec::new();
    for ((z, y, x), &v) in values.indexed_iter() {
        if ids[[z, y, x]] != 0 || !include(v) {
            continue;
        }
        count += 1;
        ids[[z, y, x]] = count;
        stack.push([z, y, x]);
        while let Some([cz, cy, cx]) = stack.pop() {
            let cv = values[[cz, cy, cx]];
            for d in &offsets {
                let (qz, qy, qx) = (cz as i64 + d[0], cy as i64 + d[1], cx as i64 + d[2]);
                if qz < 0
                    || qy < 0
                    || qx < 0
                    || qz >= nz as i64
                    || qy >= ny as i64
                    || qx >= nx as i64
                {
                    continue;
                }
                let q = [qz as usize, qy as usize, qx as usize];
                let qv = values[q];
                if ids[q] == 0 && include(qv) && same(cv, qv) {
                    ids[q] = count;
                    stack.push(q);
                }
            }
        }
    }
    Components { ids, count }
}

/// The in-bounds face neighbours of voxel `q` in a volume of shape `dim`.
pub fn face_neighbours(
    dim: (usize, usize, usize),
    q: [usize; 3],
) -> impl Iterator<Item = [usize; 3]> {
    let (nz, ny, nx) = dim;
    let [z, y, x] = q;
    [
        (z > 0).then(|| [z - 1, y, x]),
        (z + 1 < nz).then(|| [z + 1, y, x]),
        (y > 0).then(|| [z, y - 1, x]),
        (y + 1 < ny).then(|| [z, y + 1, x]),
        (x > 0).then(|| [z, y, x - 1]),
        (x + 1 < nx).then(|| [z, y, x + 1]),
    ]
    .into_iter()
    .flatten()
}

fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let up = parent[parent[i as usize] as usize];
        parent[i as usize] = up;
        i = up;
    }
    i
}

/// Joins two label trees; the smaller label becomes the root.
fn union(parent: &mut [u32], a: u32, b: u32) -> u32 {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra < rb {
        parent[rb as usize] = ra;
        ra
    } else {
        parent[ra as usize] = rb;
        rb
    }
}

/// Connected components of a binary mask, in parallel and deterministic.
///
/// Each z slab is scanned in raster order: a voxel copies the provisional label of
/// a backward neighbour, or opens a new one, and equivalences are recorded between
/// labels (not voxels), as cc3d and the classic two-pass algorithms do. Slabs are
/// joined across their boundary planes, then components are numbered by their first
/// voxel in raster order, so the result equals [`components_by`]'s for any thread
/// count.
pub fn connected_components(mask: &Array3<bool>, connectivity: Connectivity) -> Components {
    let (nz, ny, nx) = mask.dim();
    assert!(
        nz * ny * nx < u32::MAX as usize,
        "volume too large for 32-bit voxel indices"
    );
    let raster = Raster {
        dims: (nz, ny, nx),
        connectivity,
        backward: connectivity.backward(),
        slab_planes: nz.div_ceil(rayon::current_num_threads().max(1) * 2).max(1),
    };
    let inside = mask.as_slice().expect("standard layout");
    let mut ids = Array3::<u32>::zeros((nz, ny, nx));
    // Touch every page up front: page faults taken by the slab threads at once
    // contend in the kernel and made the parallel scan slower than a serial one.
    ids.par_mapv_inplace(|_| 0);
    let slab_voxels = raster.slab_planes * ny * nx;
    let slabs: Vec<Slab> = ids
        .as_slice_mut()
        .expect("standard layout")
        .par_chunks_mut(slab_voxels)
        .enumerate()
        .map(|(s, out)| raster.scan_slab(s, inside, out))
        .collect();
    // One label space: slab s's labels shifted past those of the slabs before it.
    let mut shift = Vec::with_capacity(slabs.len());
    let mut parent: Vec<u32> = vec![0];
    let mut first: Vec<usize> = vec![0];
    for slab in &slabs {
        let base = parent.len() as u32 - 1;
        shift.push(base);
        parent.extend(slab.parent[1..].iter().map(|&p| p + base));
        first.extend_from_slice(&slab.first[1..]);
    }
    drop(slabs);
    let out = ids.as_slice_mut().expect("standard layout");
    raster.join_slabs(inside, out, &shift, &mut parent);
    let (final_id, count) = number_by_first_voxel(&mut parent, &first);
    out.par_chunks_mut(slab_voxels)
        .enumerate()
        .for_each(|(s, chunk)| {
            let base = shift[s];
            for l in chunk.iter_mut().filter(|l| **l != 0) {
                *l = final_id[(*l + base) as usize];
            }
        });
    Components { ids, count }
}

/// The volume's raster order, its slabs, and the neighbours scanned before a voxel.
struct Raster {
    dims: (usize, usize, usize),
    connectivity: Connectivity,
    backward: Vec<[i64; 3]>,
    slab_planes: usize,
}

/// One slab's provisional labels 1.. (local): their equivalences, and the raster
/// index of each label's first voxel.
struct Slab {
    parent: Vec<u32>,
    first: Vec<usize>,
}

impl Raster {
    /// Backward neighbours of voxel (z, y, x) within planes z_from..=z, as indices.
    fn neighbours(&self, (z, y, x): (usize, usize, usize), z_from: usize, out: &mut Vec<usize>) {
        let (_, ny, nx) = self.dims;
        out.clear();
        if self.connectivity == Connectivity::Six {
            let i = (z * ny + y) * nx + x;
            if x > 0 {
                out.push(i - 1);
            }
            if y > 0 {
                out.push(i - nx);
            }
            if z > z_from {
                out.push(i - ny * nx);
            }
            return;
        }
        for d in &self.backward {
            let (qz, qy, qx) = (z as i64 + d[0], y as i64 + d[1], x as i64 + d[2]);
            if qz < z_from as i64 || qy < 0 || qx < 0 || qy >= ny as i64 || qx >= nx as i64 {
                continue;
            }
            out.push((qz as usize * ny + qy as usize) * nx + qx as usize);
        }
    }

    /// Scans slab `s` in raster order into `out` (its part of the ids): a voxel
    /// copies a backward neighbour's label, or opens a new one.
    fn scan_slab(&self, s: usize, inside: &[bool], out: &mut [u32]) -> Slab {
        let (nz, ny, nx) = self.dims;
        let plane = ny * nx;
        let z0 = s * self.slab_planes;
        let offset = z0 * plane;
        let mut parent: Vec<u32> = vec![0];
        let mut first: Vec<usize> = vec![0];
        let mut near = Vec::with_capacity(13);
        for z in z0..(z0 + self.slab_planes).min(nz) {
            for y in 0..ny {
                for x in 0..nx {
                    let i = (z * ny + y) * nx + x;
                    if !inside[i] {
                        continue;
                    }
                    let mut label = 0u32;
                    // Neighbours mostly carry the same label: no union then.
                    let mut join = |l: u32, parent: &mut Vec<u32>| {
                        if l != 0 && l != label {
                            label = if label == 0 {
                                l
                            } else {
                                union(parent, label, l)
                            };
                        }
                    };
                    if self.connectivity == Connectivity::Six {
                        let local = i - offset;
                        if x > 0 {
                            join(out[local - 1], &mut parent);
                        }
                        if y > 0 {
                            join(out[local - nx], &mut parent);
                        }
                        if z > z0 {
                            join(out[local - plane], &mut parent);
                        }
                    } else {
                        self.neighbours((z, y, x), z0, &mut near);
                        for &j in &near {
                            join(out[j - offset], &mut parent);
                        }
                    }
                    if label == 0 {
                        label = parent.len() as u32;
                        parent.push(label);
                        first.push(i);
                    }
                    out[i - offset] = label;
                }
            }
        }
        Slab { parent, first }
    }

    /// Joins the labels across slab boundaries: the first plane of each slab against
    /// the plane before it. `shift` maps a slab's local labels into `parent`'s.
    fn join_slabs(&self, inside: &[bool], out: &[u32], shift: &[u32], parent: &mut [u32]) {
        let (nz, ny, nx) = self.dims;
        let plane = ny * nx;
        let global = |j: usize| {
            if out[j] == 0 {
                0
            } else {
                out[j] + shift[j / (self.slab_planes * plane)]
            }
        };
        let mut near = Vec::with_capacity(13);
        for z in (self.slab_planes..nz).step_by(self.slab_planes) {
            for y in 0..ny {
                for x in 0..nx {
                    let i = (z * ny + y) * nx + x;
                    if !inside[i] {
                        continue;
                    }
                    self.neighbours((z, y, x), z - 1, &mut near);
                    for &j in &near {
                        if j < z * plane && out[j] != 0 {
                            union(parent, global(i), global(j));
                        }
                    }
                }
            }
        }
    }
}

/// Final ids 1.. per provisional label, the roots numbered by their component's
/// first voxel in raster order; and the number of components.
fn number_by_first_voxel(parent: &mut [u32], first: &[usize]) -> (Vec<u32>, u32) {
    let labels = parent.len();
    let mut root_first = vec![usize::MAX; labels];
    for l in 1..labels as u32 {
        let r = find(parent, l) as usize;
        root_first[r] = root_first[r].min(first[l as usize]);
    }
    let mut roots: Vec<u32> = (1..labels as u32)
        .filter(|&l| parent[l as usize] == l)
        .collect();
    roots.sort_by_key(|&r| root_first[r as usize]);
    let mut final_id = vec![0u32; labels];
    for (k, &r) in roots.iter().enumerate() {
        final_id[r as usize] = k as u32 + 1;
    }
    for l in 1..labels {
        final_id[l] = final_id[parent[l] as usize];
    }
    (final_id, roots.len() as u32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_voxels_are_separate_only_in_6_connectivity() {
        let mut m = Array3::from_elem((3, 3, 3), false);
        m[[0, 0, 0]] = true;
        m[[1, 1, 0]] = true; // edge contact with [0, 0, 0]
        m[[2, 2, 1]] = true; // corner contact with [1, 1, 0]
        m[[2, 2, 2]] = true;
        assert_eq!(connected_components(&m, Connectivity::Six).count, 3);
        assert_eq!(connected_components(&m, Connectivity::Eighteen).count, 2);
        assert_eq!(connected_components(&m, Connectivity::TwentySix).count, 1);
    }

    #[test]
    fn union_find_equals_flood_fill_for_every_connectivity_and_thread_count() {
        let mut state = 99u64;
        for trial in 0..12 {
            let shape = (5 + trial % 9, 6 + trial % 4, 7 + trial % 5);
            let density = 0.2 + 0.05 * (trial % 6) as f64;
            let mask = Array3::from_shape_fn(shape, |_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((state >> 33) as f64 / (1u64 << 31) as f64) < density
            });
            for c in [
                Connectivity::Six,
                Connectivity::Eighteen,
                Connectivity::TwentySix,
            ] {
                let reference = components_by(&mask, c, |v| v, |_, _| true);
                for threads in [1, 2, 5] {
                    let pool = rayon::ThreadPoolBuilder::new()
                        .num_threads(threads)
                        .build()
                        .unwrap();
                    let fast = pool.install(|| connected_components(&mask, c));
                    assert_eq!(fast.count, reference.count, "trial {trial} {c:?}");
                    assert_eq!(
                        fast.ids, reference.ids,
                        "trial {trial} {c:?} threads {threads}"
                    );
                }
            }
        }
    }
}

/// Disjoint sets of `0..n`, for grouping things joined pairwise (pieces of a
/// surface sharing edges, and the like).
#[derive(Debug, Clone)]
pub struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    pub fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n as u32).collect(),
        }
    }

    /// The root of `i`'s set: the smallest member joined so far.
    pub fn find(&mut self, i: usize) -> usize {
        find(&mut self.parent, i as u32) as usize
    }

    pub fn union(&mut self, a: usize, b: usize) {
        union(&mut self.parent, a as u32, b as u32);
    }
}
