//! Interface distances: each mesh's interfaces sampled at the grid step and measured
//! to the other's triangles.

use super::*;

/// Interface triangles of a mesh: faces between tets of different particles
/// (the matrix counts as one), as point triples.
pub(super) fn interfaces(
    mesh: &TetMesh,
    particles: &Particles,
    faces: &HashMap<[u32; 3], (u32, u32)>,
) -> Vec<[[f64; 3]; 3]> {
    let mut out: Vec<([u32; 3], [[f64; 3]; 3])> = faces
        .iter()
        .filter(|(_, &(a, b))| {
            b != u32::MAX && particles.of_tet[a as usize] != particles.of_tet[b as usize]
        })
        .map(|(f, _)| (*f, f.map(|v| mesh.points[v as usize])))
        .collect();
    out.sort_unstable_by_key(|(f, _)| *f);
    out.into_iter().map(|(_, t)| t).collect()
}

/// Distance from `p` to triangle `t`.
pub(super) fn distance_to_triangle(p: [f64; 3], t: &[[f64; 3]; 3]) -> f64 {
    norm(sub(p, closest_on_triangle(p, *t).0))
}

/// Triangles bucketed in cubic cells for nearest-triangle queries.
pub(super) struct TriangleGrid<'a> {
    pub(super) triangles: &'a [[[f64; 3]; 3]],
    pub(super) cell: f64,
    pub(super) buckets: HashMap<[i64; 3], Vec<u32>>,
    pub(super) lo: [i64; 3],
    pub(super) hi: [i64; 3],
}

impl<'a> TriangleGrid<'a> {
    pub(super) fn new(triangles: &'a [[[f64; 3]; 3]], cell: f64) -> Self {
        let mut buckets: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        for (i, t) in triangles.iter().enumerate() {
            let mut a = [0i64; 3];
            let mut b = [0i64; 3];
            for k in 0..3 {
                let (mn, mx) = t
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(m, x), p| {
                        (m.min(p[k]), x.max(p[k]))
                    });
                a[k] = (mn / cell).floor() as i64;
                b[k] = (mx / cell).floor() as i64;
                lo[k] = lo[k].min(a[k]);
                hi[k] = hi[k].max(b[k]);
            }
            for z in a[2]..=b[2] {
                for y in a[1]..=b[1] {
                    for x in a[0]..=b[0] {
                        buckets.entry([x, y, z]).or_default().push(i as u32);
                    }
                }
            }
        }
        TriangleGrid {
            triangles,
            cell,
            buckets,
            lo,
            hi,
        }
    }

    pub(super) fn distance(&self, p: [f64; 3]) -> f64 {
        let c = p.map(|x| (x / self.cell).floor() as i64);
        let mut best = f64::INFINITY;
        // Cells at Chebyshev distance r hold every triangle nearer than r cells; none
        // is nearer than the occupied box.
        let reach = (0..3)
            .map(|k| (c[k] - self.lo[k]).abs().max((self.hi[k] - c[k]).abs()))
            .max()
            .unwrap_or(0);
        let start = (0..3)
            .map(|k| (self.lo[k] - c[k]).max(c[k] - self.hi[k]).max(0))
            .max()
            .unwrap_or(0);
        for r in start..=reach {
            // Only the shell's cells inside the occupied box.
            let span = |k: usize| (c[k] - r).max(self.lo[k])..=(c[k] + r).min(self.hi[k]);
            for z in span(2) {
                for y in span(1) {
                    for x in span(0) {
                        let shell = (x - c[0]).abs().max((y - c[1]).abs()).max((z - c[2]).abs());
                        if shell != r {
                            continue;
                        }
                        if let Some(list) = self.buckets.get(&[x, y, z]) {
                            for &t in list {
                                best =
                                    best.min(distance_to_triangle(p, &self.triangles[t as usize]));
                            }
                        }
                    }
                }
            }
            if best <= r as f64 * self.cell {
                break;
            }
        }
        best
    }
}

/// Points on each triangle at spacing at most `spacing` (a barycentric lattice),
/// each with its share of the triangle's area.
pub(super) fn samples(triangles: &[[[f64; 3]; 3]], spacing: f64) -> Vec<([f64; 3], f64)> {
    let mut out = Vec::new();
    for t in triangles {
        let edge = |i: usize, j: usize| {
            let d = sub(t[i], t[j]);
            dot(d, d).sqrt()
        };
        let longest = edge(0, 1).max(edge(1, 2)).max(edge(2, 0));
        let n = ((longest / spacing).ceil() as usize).clamp(1, 64);
        let area = 0.5 * {
            let c = cross(sub(t[1], t[0]), sub(t[2], t[0]));
            dot(c, c).sqrt()
        };
        let count = (n + 1) * (n + 2) / 2;
        for i in 0..=n {
            for j in 0..=n - i {
                let (u, v) = (i as f64 / n as f64, j as f64 / n as f64);
                let w = 1.0 - u - v;
                let p = [0, 1, 2].map(|k| w * t[0][k] + u * t[1][k] + v * t[2][k]);
                out.push((p, area / count as f64));
            }
        }
    }
    out
}

/// Max and area-weighted mean distance from samples of `from` to `to`.
pub(super) fn directed(from: &[([f64; 3], f64)], to: &TriangleGrid) -> (f64, f64) {
    if from.is_empty() || to.triangles.is_empty() {
        return (0.0, 0.0);
    }
    let d: Vec<f64> = from.par_iter().map(|(p, _)| to.distance(*p)).collect();
    let max = d.iter().copied().fold(0.0, f64::max);
    let weight: f64 = from.iter().map(|s| s.1).sum();
    let mean =
        d.iter().zip(from).map(|(d, s)| d * s.1).sum::<f64>() / weight.max(f64::MIN_POSITIVE);
    (max, mean)
}
