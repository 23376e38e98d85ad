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
