//! The analytic sample shapes: a z-axis cylinder or an axis-aligned box, in mm.

use serde::{Deserialize, Serialize};

/// A cylindrical sample, axis along z, in world coordinates (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cylinder {
    pub centre: [f64; 2],
    pub radius: f64,
    pub z_min: f64,
    pub z_max: f64,
}

impl Cylinder {
    /// Whether the world point `(x, y, z)` lies inside.
    pub fn contains(&self, p: [f64; 3]) -> bool {
        let dx = p[0] - self.centre[0];
        let dy = p[1] - self.centre[1];
        dx * dx + dy * dy <= self.radius * self.radius && p[2] >= self.z_min && p[2] <= self.z_max
    }

    pub fn volume(&self) -> f64 {
        std::f64::consts::PI * self.radius * self.radius * (self.z_max - self.z_min)
    }
}

/// An axis-aligned box sample, corners in world coordinates (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SampleBox {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

impl SampleBox {
    pub fn contains(&self, p: [f64; 3]) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }

    pub fn volume(&self) -> f64 {
        (0..3).map(|k| self.max[k] - self.min[k]).product()
    }
}

/// The analytic outer surface of the sample, onto which the surface stage projects
/// the outer faces.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleShape {
    Cylinder(Cylinder),
    Box(SampleBox),
}

impl SampleShape {
    pub fn contains(&self, p: [f64; 3]) -> bool {
        match self {
            SampleShape::Cylinder(c) => c.contains(p),
            SampleShape::Box(b) => b.contains(p),
        }
    }

    pub fn volume(&self) -> f64 {
        match self {
            SampleShape::Cylinder(c) => c.volume(),
            SampleShape::Box(b) => b.volume(),
        }
    }
}

impl SampleShape {
    /// Distance in mm from `(x, y)` inward to the lateral surface (negative outside).
    pub fn lateral_depth(&self, p: [f64; 3]) -> f64 {
        match self {
            SampleShape::Cylinder(c) => {
                c.radius - ((p[0] - c.centre[0]).powi(2) + (p[1] - c.centre[1]).powi(2)).sqrt()
            }
            SampleShape::Box(b) => (0..2)
                .map(|k| (p[k] - b.min[k]).min(b.max[k] - p[k]))
                .fold(f64::INFINITY, f64::min),
        }
    }

    /// Distance in mm from `z` inward to the nearer of the top and bottom faces.
    pub fn axial_depth(&self, p: [f64; 3]) -> f64 {
        let (lo, hi) = self.z_range();
        (p[2] - lo).min(hi - p[2])
    }

    /// Distance in mm from `p` inward to the nearest face of the sample (negative
    /// outside).
    pub fn depth(&self, p: [f64; 3]) -> f64 {
        self.lateral_depth(p).min(self.axial_depth(p))
    }

    /// `p` moved inward, as little as it takes, to `margin` mm or more from every
    /// face of the sample (radially on the cylinder, along the normal of a plane).
    pub fn moved_inside(&self, mut p: [f64; 3], margin: f64) -> [f64; 3] {
        let clamp = |x: f64, lo: f64, hi: f64| {
            if lo <= hi {
                x.clamp(lo, hi)
            } else {
                x
            }
        };
        let (lo, hi) = self.z_range();
        p[2] = clamp(p[2], lo + margin, hi - margin);
        match self {
            SampleShape::Cylinder(c) => {
                let r = self.axis_distance(p);
                let limit = c.radius - margin;
                if r > limit && limit > 0.0 {
                    let scale = limit / r;
                    p[0] = c.centre[0] + (p[0] - c.centre[0]) * scale;
                    p[1] = c.centre[1] + (p[1] - c.centre[1]) * scale;
                }
            }
            SampleShape::Box(b) => {
                for (k, x) in p.iter_mut().enumerate().take(2) {
                    *x = clamp(*x, b.min[k] + margin, b.max[k] - margin);
                }
            }
        }
        p
    }

    /// Distance in mm from the sample's axis (its centre in x, y).
    pub fn axis_distance(&self, p: [f64; 3]) -> f64 {
        let c = self.axis();
        ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt()
    }

    /// The centre of the sample in x, y.
    pub fn axis(&self) -> [f64; 2] {
        match self {
            SampleShape::Cylinder(c) => c.centre,
            SampleShape::Box(b) => [0.5 * (b.min[0] + b.max[0]), 0.5 * (b.min[1] + b.max[1])],
        }
    }

    pub fn z_range(&self) -> (f64, f64) {
        match self {
            SampleShape::Cylinder(c) => (c.z_min, c.z_max),
            SampleShape::Box(b) => (b.min[2], b.max[2]),
        }
    }

    /// Half the smallest lateral width: the largest inward margin that leaves a sample.
    pub fn lateral_half_width(&self) -> f64 {
        match self {
            SampleShape::Cylinder(c) => c.radius,
            SampleShape::Box(b) => 0.5 * (b.max[0] - b.min[0]).min(b.max[1] - b.min[1]),
        }
    }

    /// The shape moved inward by `lateral` mm on its sides and `axial` mm at top and
    /// bottom; None if nothing would remain.
    pub fn shrunk(&self, lateral: f64, axial: f64) -> Option<SampleShape> {
        let (lo, hi) = self.z_range();
        if lateral >= self.lateral_half_width() || lo + axial >= hi - axial {
            return None;
        }
        Some(match *self {
            SampleShape::Cylinder(c) => SampleShape::Cylinder(Cylinder {
                radius: c.radius - lateral,
                z_min: c.z_min + axial,
                z_max: c.z_max - axial,
                ..c
            }),
            SampleShape::Box(b) => SampleShape::Box(SampleBox {
                min: [b.min[0] + lateral, b.min[1] + lateral, b.min[2] + axial],
                max: [b.max[0] - lateral, b.max[1] - lateral, b.max[2] - axial],
            }),
        })
    }

    pub fn as_cylinder(&self) -> Option<Cylinder> {
        match self {
            SampleShape::Cylinder(c) => Some(*c),
            SampleShape::Box(_) => None,
        }
    }

    /// The same shape between `z_min` and `z_max`.
    pub fn with_z_range(&self, z_min: f64, z_max: f64) -> SampleShape {
        match *self {
            SampleShape::Cylinder(c) => SampleShape::Cylinder(Cylinder { z_min, z_max, ..c }),
            SampleShape::Box(b) => SampleShape::Box(SampleBox {
                min: [b.min[0], b.min[1], z_min],
                max: [b.max[0], b.max[1], z_max],
            }),
        }
    }

    /// One line for reports.
    pub fn describe(&self) -> String {
        match self {
            SampleShape::Cylinder(c) => format!(
                "cylinder centre ({:.3}, {:.3}) r = {:.3} mm, z {:.3}..{:.3} mm",
                c.centre[0], c.centre[1], c.radius, c.z_min, c.z_max
            ),
            SampleShape::Box(b) => format!(
                "box x {:.3}..{:.3}, y {:.3}..{:.3}, z {:.3}..{:.3} mm",
                b.min[0], b.max[0], b.min[1], b.max[1], b.min[2], b.max[2]
            ),
        }
    }
}
