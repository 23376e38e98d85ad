//! A picture of the tet mesh cut open, drawn on the CPU: the quarter of the sample
//! facing the viewer is taken away by two planes through its centre; the sections
//! of the tets on those planes and the sample's outer surface around them are
//! drawn coloured by region, shaded, with the element edges where they are large
//! enough to see.

use rayon::prelude::*;

use super::picture::{shade, Palette, Picture};
use crate::model::mesh_math::{bounding_box, cross, dot, norm, sub};
use crate::model::TetMesh;

const BACKGROUND: [u8; 3] = [255, 255, 255];
/// Triangles whose smallest height is below this (pixels) get no edge lines: a
/// dense mesh would otherwise turn to ink.
const EDGES_FROM_PX: f64 = 5.0;

/// The section of a tet by the plane `p[axis] = at`: a convex polygon (3 or 4
/// corners), or none.
fn section(corners: [[f64; 3]; 4], axis: usize, at: f64) -> Vec<[f64; 3]> {
    let side = corners.map(|p| p[axis] - at);
    let mut out = Vec::with_capacity(4);
    for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
        if (side[a] < 0.0) != (side[b] < 0.0) {
            let t = side[a] / (side[a] - side[b]);
            out.push([0, 1, 2].map(|k| corners[a][k] + t * (corners[b][k] - corners[a][k])));
        }
    }
    if out.len() < 3 {
        return Vec::new();
    }
    // Corners in order around their centre, in the plane's two other axes.
    let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
    let n = out.len() as f64;
    let c = out
        .iter()
        .fold([0.0; 2], |acc, p| [acc[0] + p[u] / n, acc[1] + p[v] / n]);
    out.sort_by(|p, q| {
        let angle = |p: &[f64; 3]| (p[v] - c[1]).atan2(p[u] - c[0]);
        angle(p).total_cmp(&angle(q))
    });
    out
}

/// `polygon` clipped to the half-space `p[axis] * sign <= at * sign`.
fn clip(polygon: &[[f64; 3]], axis: usize, at: f64, sign: f64) -> Vec<[f64; 3]> {
    let inside = |p: &[f64; 3]| (p[axis] - at) * sign <= 0.0;
    let mut out = Vec::with_capacity(polygon.len() + 1);
    for (i, p) in polygon.iter().enumerate() {
        let q = &polygon[(i + 1) % polygon.len()];
        if inside(p) {
            out.push(*p);
        }
        if inside(p) != inside(q) {
            let t = (at - p[axis]) / (q[axis] - p[axis]);
            out.push([0, 1, 2].map(|k| p[k] + t * (q[k] - p[k])));
        }
    }
    out
}

/// The two cut planes' sections, each with its tet's region: on x = centre where
/// y is below the centre, and on y = centre where x is above it.
fn sections(mesh: &TetMesh, centre: [f64; 3]) -> Vec<(Vec<[f64; 3]>, u32, [f64; 3])> {
    // (plane axis, the other axis' clip: keep p[axis] * sign <= centre * sign, normal)
    let planes = [(0, 1, 1.0, [1.0, 0.0, 0.0]), (1, 0, -1.0, [0.0, -1.0, 0.0])];
    mesh.tets
        .par_iter()
        .zip(&mesh.tet_region)
        .flat_map_iter(|(tet, &region)| {
            let corners = tet.map(|v| mesh.points[v as usize]);
            planes
                .iter()
                .filter_map(move |&(axis, other, sign, normal)| {
                    let polygon = section(corners, axis, centre[axis]);
                    if polygon.is_empty() {
                        return None;
                    }
                    let polygon = clip(&polygon, other, centre[other], sign);
                    (polygon.len() >= 3).then_some((polygon, region, normal))
                })
        })
        .collect()
}

/// The faces of the kept tets that no other kept tet shares (with every tet kept,
/// the mesh's outer surface), each with the region behind it, its corners ordered
/// so that its normal points out of its tet.
fn open_faces(mesh: &TetMesh, keep: &[bool]) -> Vec<([u32; 3], u32)> {
    const FACES: [[usize; 4]; 4] = [[1, 2, 3, 0], [0, 3, 2, 1], [0, 1, 3, 2], [0, 2, 1, 3]];
    let mut faces: Vec<([u32; 3], u32, u8)> = mesh
        .tets
        .iter()
        .enumerate()
        .filter(|(t, _)| keep[*t])
        .flat_map(|(t, tet)| {
            FACES.iter().enumerate().map(move |(k, f)| {
                let mut key = [tet[f[0]], tet[f[1]], tet[f[2]]];
                key.sort_unstable();
                (key, t as u32, k as u8)
            })
        })
        .collect();
    faces.par_sort_unstable();
    let mut open = Vec::new();
    let mut i = 0;
    while i < faces.len() {
        let mut j = i + 1;
        while j < faces.len() && faces[j].0 == faces[i].0 {
            j += 1;
        }
        if j == i + 1 {
            let (_, t, k) = faces[i];
            let tet = mesh.tets[t as usize];
            let f = FACES[k as usize];
            let p = |a: usize| mesh.points[tet[f[a]] as usize];
            let mut corners = [tet[f[0]], tet[f[1]], tet[f[2]]];
            let n = cross(sub(p(1), p(0)), sub(p(2), p(0)));
            if dot(n, sub(p(3), p(0))) > 0.0 {
                corners.swap(1, 2);
            }
            open.push((corners, mesh.tet_region[t as usize]));
        }
        i = j;
    }
    open
}

/// The camera: an orthographic view from above the removed quarter.
struct Camera {
    right: [f64; 3],
    up: [f64; 3],
    /// Towards the viewer.
    toward: [f64; 3],
    light: [f64; 3],
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a).max(f64::MIN_POSITIVE);
    a.map(|c| c / n)
}

impl Camera {
    fn new() -> Camera {
        let toward = unit([1.0, -1.0, 0.9]);
        let right = unit(cross([0.0, 0.0, 1.0], toward));
        let up = cross(toward, right);
        Camera {
            right,
            up,
            toward,
            light: unit([0.6, -1.0, 1.6]),
        }
    }
}

/// The mesh cut open, `size` pixels along the longer side, with a red ring at
/// each of `marks` (world points, drawn over whatever hides them).
pub fn cut_view(mesh: &TetMesh, palette: &Palette, size: usize, marks: &[[f64; 3]]) -> Picture {
    let (lo, hi) = bounding_box(&mesh.points);
    if mesh.tets.is_empty() || !lo[0].is_finite() {
        return Picture::new(size, size, BACKGROUND);
    }
    let centre = [0, 1, 2].map(|k| 0.5 * (lo[k] + hi[k]));
    let camera = Camera::new();
    let view = |p: [f64; 3]| {
        let d = sub(p, centre);
        [
            dot(d, camera.right),
            dot(d, camera.up),
            dot(d, camera.toward),
        ]
    };
    let (plo, phi) = bounding_box(&mesh.points.iter().map(|&p| view(p)).collect::<Vec<_>>());
    let margin = 0.04 * size as f64;
    let scale = (size as f64 - 2.0 * margin) / (phi[0] - plo[0]).max(phi[1] - plo[1]).max(1e-12);
    let width = ((phi[0] - plo[0]) * scale + 2.0 * margin).ceil() as usize;
    let height = ((phi[1] - plo[1]) * scale + 2.0 * margin).ceil() as usize;
    let to_pixel = |p: [f64; 3]| {
        let q = view(p);
        [
            (q[0] - plo[0]) * scale + margin,
            (phi[1] - q[1]) * scale + margin,
            q[2],
        ]
    };
    let mut canvas = Canvas {
        picture: Picture::new(width, height, BACKGROUND),
        depth: vec![f64::NEG_INFINITY; width * height],
    };
    let mut draw = |polygon: &[[f64; 3]], region: u32, normal: [f64; 3]| {
        if dot(normal, camera.toward) <= 0.0 {
            return;
        }
        let light = 0.4 + 0.6 * dot(normal, camera.light).max(0.0);
        let colour = shade(palette.colour(region), light);
        let screen: Vec<[f64; 3]> = polygon.iter().map(|&p| to_pixel(p)).collect();
        canvas.fill_polygon(&screen, colour);
    };
    for (corners, region) in open_faces(mesh, &vec![true; mesh.tets.len()]) {
        let p = corners.map(|v| mesh.points[v as usize]);
        let normal = unit(cross(sub(p[1], p[0]), sub(p[2], p[0])));
        // What is left of it: the part at or below the centre's x, and the part
        // above it that is at or above the centre's y.
        let low_x = clip(&p, 0, centre[0], 1.0);
        let high_x = clip(&clip(&p, 0, centre[0], -1.0), 1, centre[1], -1.0);
        for part in [low_x, high_x] {
            if part.len() >= 3 {
                draw(&part, region, normal);
            }
        }
    }
    for (polygon, region, normal) in sections(mesh, centre) {
        draw(&polygon, region, normal);
    }
    for &mark in marks {
        let [x, y, _] = to_pixel(mark);
        ring(&mut canvas.picture, x, y, MARK_RADIUS_PX);
    }
    canvas.picture
}

/// Rings around the worst tets, pixels.
const MARK_RADIUS_PX: f64 = 6.0;
const MARK: [u8; 3] = [220, 0, 0];

/// A ring of `radius` pixels (2 wide) centred at (x, y).
fn ring(picture: &mut Picture, x: f64, y: f64, radius: f64) {
    let reach = (radius + 2.0).ceil() as i64;
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            let (px, py) = (x.floor() as i64 + dx, y.floor() as i64 + dy);
            if px < 0 || py < 0 || px as usize >= picture.width || py as usize >= picture.height {
                continue;
            }
            let d = (px as f64 + 0.5 - x).hypot(py as f64 + 0.5 - y);
            if (d - radius).abs() <= 1.0 {
                picture.set(px as usize, py as usize, MARK);
            }
        }
    }
}

/// A picture with its depth buffer (towards the viewer: larger is nearer).
struct Canvas {
    picture: Picture,
    depth: Vec<f64>,
}

impl Canvas {
    /// A convex polygon in pixels (x, y, depth), its outline darker where it is
    /// large enough to show.
    fn fill_polygon(&mut self, s: &[[f64; 3]], colour: [u8; 3]) {
        let extent = |k: usize| {
            let (lo, hi) = s
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
                    (a.min(p[k]), b.max(p[k]))
                });
            hi - lo
        };
        let lines = extent(0).min(extent(1)) >= EDGES_FROM_PX;
        let n = s.len();
        for i in 1..n - 1 {
            // Fan triangle (0, i, i + 1): its edge k is opposite its corner k; only
            // the polygon's own sides are outlined.
            let outline = [lines, lines && i + 1 == n - 1, lines && i == 1];
            fill_triangle(
                &mut self.picture,
                &mut self.depth,
                [s[0], s[i], s[i + 1]],
                colour,
                outline,
            );
        }
    }
}

/// Draws one triangle (pixel x, pixel y, depth towards the viewer) where it is
/// nearer than what is drawn, with its edges (each opposite its corner) darker
/// where `outline` says.
fn fill_triangle(
    picture: &mut Picture,
    depth: &mut [f64],
    s: [[f64; 3]; 3],
    colour: [u8; 3],
    outline: [bool; 3],
) {
    let edge = |a: [f64; 3], b: [f64; 3], x: f64, y: f64| {
        (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])
    };
    let area = edge(s[0], s[1], s[2][0], s[2][1]);
    if area.abs() < 1e-12 {
        return;
    }
    let lengths = [0, 1, 2].map(|k| {
        let (a, b) = (s[(k + 1) % 3], s[(k + 2) % 3]);
        (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-12)
    });
    let x0 = s
        .iter()
        .map(|p| p[0])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let y0 = s
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min)
        .floor()
        .max(0.0) as usize;
    let x1 = (s.iter().map(|p| p[0]).fold(0.0, f64::max).ceil() as usize).min(picture.width);
    let y1 = (s.iter().map(|p| p[1]).fold(0.0, f64::max).ceil() as usize).min(picture.height);
    let dark = shade(colour, 0.7);
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
            // Barycentric weights of corner k: the edge opposite it.
            let w = [0, 1, 2].map(|k| edge(s[(k + 1) % 3], s[(k + 2) % 3], px, py) / area);
            if w.iter().any(|&c| c < 0.0) {
                continue;
            }
            let z = w[0] * s[0][2] + w[1] * s[1][2] + w[2] * s[2][2];
            let i = y * picture.width + x;
            if z <= depth[i] {
                continue;
            }
            depth[i] = z;
            let on_edge = (0..3).any(|k| outline[k] && w[k] * area.abs() / lengths[k] < 0.6);
            picture.set(x, y, if on_edge { dark } else { colour });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::TagTable;

    /// A unit cube of 5 tets: one inner tet (region 2) and four corners (region 1).
    fn cube() -> TetMesh {
        let points = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 1.0],
            [1.0, 1.0, 1.0],
            [0.0, 1.0, 1.0],
        ];
        let tets = vec![
            [0, 1, 3, 4],
            [1, 2, 3, 6],
            [1, 4, 5, 6],
            [3, 4, 6, 7],
            [1, 3, 4, 6],
        ];
        TetMesh {
            points,
            tets,
            tet_region: vec![1, 1, 1, 1, 2],
            faces: Vec::new(),
            face_tag: Vec::new(),
            tags: TagTable::named(vec![(1, "matrix".into()), (2, "particle_2".into())], vec![]),
            sample: None,
        }
    }

    #[test]
    fn the_open_faces_close_what_is_kept() {
        let mesh = cube();
        // All kept: the cube's 12 outer triangles.
        assert_eq!(open_faces(&mesh, &[true; 5]).len(), 12);
        // Without the inner tet: those 12 and its 4 faces, seen from the corners.
        let open = open_faces(&mesh, &[true, true, true, true, false]);
        assert_eq!(open.len(), 16);
        // Outward normals: the faces enclose the kept tets' volume (divergence
        // theorem), 1 for the cube, 1 - 1/3 without the inner tet.
        let enclosed = |faces: &[([u32; 3], u32)]| -> f64 {
            faces
                .iter()
                .map(|(c, _)| {
                    let p = c.map(|v| mesh.points[v as usize]);
                    dot(p[0], cross(p[1], p[2])) / 6.0
                })
                .sum()
        };
        assert!((enclosed(&open_faces(&mesh, &[true; 5])) - 1.0).abs() < 1e-12);
        assert!((enclosed(&open) - 2.0 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn the_view_shows_the_inner_region_through_the_cut() {
        let mesh = cube();
        let palette = Palette::default();
        let picture = cut_view(&mesh, &palette, 200, &[]);
        let mut colours = std::collections::HashMap::new();
        for y in 0..picture.height {
            for x in 0..picture.width {
                *colours.entry(picture.get(x, y)).or_insert(0usize) += 1;
            }
        }
        let background = colours[&BACKGROUND];
        assert!(
            background < picture.width * picture.height,
            "nothing was drawn"
        );
        // The particle's hue shows: some pixel is not grey.
        let particle = palette.colour(2);
        let tinted = colours
            .keys()
            .filter(|c| {
                let (max, min) = (*c.iter().max().unwrap(), *c.iter().min().unwrap());
                max - min > 40
            })
            .count();
        assert!(tinted > 0, "the particle {particle:?} is not in view");
    }
}
