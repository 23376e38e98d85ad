use ndarray::Array3;

/// Connected components of a mask.
pub struct Components {
    /// 0 where the mask is false, else the component id (1-based, in raster order of
    /// each component's first voxel).
    pub ids: Array3<u32>,
    pub count: u32,
}

const NEIGHBOURS_6: [[i64; 3]; 6] = [
    [-1, 0, 0],
    [1, 0, 0],
    [0, -1, 0],
    [0, 1, 0],
    [0, 0, -1],
    [0, 0, 1],
];

/// 6-connected components of the voxels where `same(a, b)` joins neighbours `a`, `b`
/// and `include(v)` holds, by flood fill in raster order (deterministic).
pub fn components_by<T: Copy>(
    values: &Array3<T>,
    include: impl Fn(T) -> bool,
    same: impl Fn(T, T) -> bool,
) -> Components {
    let (nz, ny, nx) = values.dim();
    let mut ids = Array3::<u32>::zeros((nz, ny, nx));
    let mut count = 0u32;
    let mut stack: Vec<[usize; 3]> = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let v = values[[z, y, x]];
                if ids[[z, y, x]] != 0 || !include(v) {
                    continue;
                }
                count += 1;
                ids[[z, y, x]] = count;
                stack.push([z, y, x]);
                while let Some([cz, cy, cx]) = stack.pop() {
                    let cv = values[[cz, cy, cx]];
                    for d in NEIGHBOURS_6 {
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
        }
    }
    Components { ids, count }
}

/// 6-connected components of a binary mask.
pub fn connected_components(mask: &Array3<bool>) -> Components {
    components_by(mask, |v| v, |_, _| true)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_voxels_are_separate_components() {
        let mut m = Array3::from_elem((3, 3, 3), false);
        m[[0, 0, 0]] = true;
        m[[1, 1, 0]] = true;
        m[[2, 2, 2]] = true;
        m[[2, 2, 1]] = true;
        let c = connected_components(&m);
        assert_eq!(c.count, 3);
        assert_eq!(c.ids[[2, 2, 1]], c.ids[[2, 2, 2]]);
    }
}
