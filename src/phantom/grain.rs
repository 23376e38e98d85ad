//! The phantom's grains: rough, randomly oriented ellipsoids (aggregates, sand and
//! pores) with a signed distance.

use super::rng::Rng;

#[derive(Clone, Copy, PartialEq)]
pub(super) enum Kind {
    Aggregate,
    Sand,
    Pore,
}

/// A rough ellipsoid in index space `(z, y, x)`, sizes in voxels.
#[derive(Clone)]
pub(super) struct Grain {
    pub(super) kind: Kind,
    pub(super) centre: [f64; 3],
    /// Rows are the local axes.
    pub(super) rot: [[f64; 3]; 3],
    pub(super) axes: [f64; 3],
    pub(super) rough: Vec<([f64; 3], f64, f64)>,
}

impl Grain {
    /// Approximate signed distance in voxels, positive inside.
    pub(super) fn signed(&self, p: [f64; 3]) -> f64 {
        let d = [
            p[0] - self.centre[0],
            p[1] - self.centre[1],
            p[2] - self.centre[2],
        ];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if len < 1e-9 {
            return self.axes[2];
        }
        let mut q2 = 0.0;
        for k in 0..3 {
            let l = self.rot[k][0] * d[0] + self.rot[k][1] * d[1] + self.rot[k][2] * d[2];
            q2 += (l / self.axes[k]).powi(2);
        }
        let q = q2.sqrt();
        let u = [d[0] / len, d[1] / len, d[2] / len];
        let rough: f64 = 1.0
            + self
                .rough
                .iter()
                .map(|(f, phase, amp)| {
                    amp * (f[0] * u[0] + f[1] * u[1] + f[2] * u[2] + phase).sin()
                })
                .sum::<f64>();
        (rough - q) * len / q
    }

    pub(super) fn bound(&self) -> f64 {
        self.axes[0] * (1.0 + self.rough.iter().map(|r| r.2).sum::<f64>()) + 1.0
    }

    /// Index bounds of voxels within `margin` of the grain, clipped to the grid.
    pub(super) fn bbox(&self, margin: f64, n: usize) -> [std::ops::Range<usize>; 3] {
        let b = self.bound() + margin;
        [0, 1, 2].map(|k| {
            let lo = (self.centre[k] - b).floor().max(0.0) as usize;
            let hi = ((self.centre[k] + b).ceil() + 1.0).clamp(0.0, n as f64) as usize;
            lo.min(hi)..hi
        })
    }
}

pub(super) fn random_rotation(rng: &mut Rng) -> [[f64; 3]; 3] {
    // Shoemake's uniform random unit quaternion.
    let (u1, u2, u3) = (
        rng.unit(),
        rng.unit() * std::f64::consts::TAU,
        rng.unit() * std::f64::consts::TAU,
    );
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let (w, x, y, z) = (a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos());
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

pub(super) fn make_grain(rng: &mut Rng, kind: Kind, diameter_vox: f64) -> Grain {
    let (r1, r2, amp) = match kind {
        Kind::Pore => (1.0, 1.0, 0.0),
        _ => {
            let r1 = rng.range(0.7, 0.95);
            (r1, rng.range(0.55, 0.85).min(r1), rng.range(0.015, 0.035))
        }
    };
    let a = 0.5 * diameter_vox / (r1 * r2).cbrt();
    let rough = (0..if amp > 0.0 { 3 } else { 0 })
        .map(|_| {
            let d = rng.direction();
            let k = rng.range(2.0, 4.0);
            (
                [d[0] * k, d[1] * k, d[2] * k],
                rng.range(0.0, std::f64::consts::TAU),
                amp,
            )
        })
        .collect();
    Grain {
        kind,
        centre: [0.0; 3],
        rot: random_rotation(rng),
        axes: [a, a * r1, a * r2],
        rough,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::phantom::rng::Rng;

    #[test]
    fn grain_signed_distance_is_positive_at_centre_and_negative_far_away() {
        let mut rng = Rng::new(3);
        let mut g = make_grain(&mut rng, Kind::Aggregate, 10.0);
        g.centre = [20.0, 20.0, 20.0];
        assert!(g.signed([20.0, 20.0, 20.0]) > 0.0);
        assert!(g.signed([20.0, 20.0, 40.0]) < 0.0);
    }
}
