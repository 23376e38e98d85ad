//! Gmsh 4.1 output, ASCII or binary: one surface entity per face tag and one volume
//! entity per region, each carrying the physical group of the same id and name, the
//! volumes bounded by the surfaces that touch them; nodes classified on the first
//! entity whose elements use them. A cut face's entity (`particle_<l>_cut_top`) is
//! also in its part's group (`top`), so `top` holds every face on the top plane.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Write;
use std::path::Path;

use super::msh::{gmsh_types, GmshIds};
use super::nodes::ElementNodes;
use crate::error::Result;
use crate::model::TetMesh;
use crate::shared::write_atomic;

/// Tokens of a section: ASCII (space separated, lines as the format lays them out)
/// or binary (little-endian `size_t` = u64, `int` = i32, `double` = f64).
struct Section<'a> {
    out: &'a mut dyn Write,
    binary: bool,
    line_start: bool,
}

impl Section<'_> {
    fn token(&mut self, text: std::fmt::Arguments) -> std::io::Result<()> {
        if !self.line_start {
            self.out.write_all(b" ")?;
        }
        self.line_start = false;
        self.out.write_fmt(text)
    }
    fn size(&mut self, v: usize) -> std::io::Result<()> {
        if self.binary {
            self.out.write_all(&(v as u64).to_le_bytes())
        } else {
            self.token(format_args!("{v}"))
        }
    }
    fn int(&mut self, v: i32) -> std::io::Result<()> {
        if self.binary {
            self.out.write_all(&v.to_le_bytes())
        } else {
            self.token(format_args!("{v}"))
        }
    }
    fn double(&mut self, v: f64) -> std::io::Result<()> {
        if self.binary {
            self.out.write_all(&v.to_le_bytes())
        } else {
            self.token(format_args!("{v:.17e}"))
        }
    }
    fn end_line(&mut self) -> std::io::Result<()> {
        if !self.binary {
            self.out.write_all(b"\n")?;
        }
        self.line_start = true;
        Ok(())
    }
}

/// An entity: its elements (indices into the mesh's faces or tets) and bounding box.
struct Entity {
    elements: Vec<usize>,
    min: [f64; 3],
    max: [f64; 3],
}

impl Entity {
    fn new() -> Entity {
        Entity {
            elements: Vec::new(),
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        }
    }
    fn add(&mut self, element: usize, nodes: &[u32], points: &[[f64; 3]]) {
        self.elements.push(element);
        for &n in nodes {
            for (k, &c) in points[n as usize].iter().enumerate() {
                self.min[k] = self.min[k].min(c);
                self.max[k] = self.max[k].max(c);
            }
        }
    }
}

/// How the mesh goes into Gmsh 4.1's entities.
struct Layout {
    /// One surface entity per face tag, one volume entity per region.
    surfaces: BTreeMap<u32, Entity>,
    volumes: BTreeMap<u32, Entity>,
    /// The surfaces that bound each volume: the tags of the faces its tets touch.
    bounding: BTreeMap<u32, BTreeSet<u32>>,
    /// The nodes classified on each entity `(dim, tag)`.
    node_blocks: BTreeMap<(i32, u32), Vec<usize>>,
}

impl Layout {
    fn new(mesh: &TetMesh, nodes: &ElementNodes) -> Layout {
        let points: &[[f64; 3]] = &nodes.points;
        let mut surfaces: BTreeMap<u32, Entity> = BTreeMap::new();
        for (f, &tag) in mesh.face_tag.iter().enumerate() {
            surfaces
                .entry(tag)
                .or_insert_with(Entity::new)
                .add(f, nodes.face(f), points);
        }
        let mut volumes: BTreeMap<u32, Entity> = BTreeMap::new();
        for (t, &region) in mesh.tet_region.iter().enumerate() {
            volumes
                .entry(region)
                .or_insert_with(Entity::new)
                .add(t, nodes.tet(t), points);
        }
        let mut bounding: BTreeMap<u32, BTreeSet<u32>> = BTreeMap::new();
        for (sides, &tag) in super::sides::face_sides(mesh).iter().zip(&mesh.face_tag) {
            for side in sides {
                bounding
                    .entry(mesh.tet_region[side.tet])
                    .or_default()
                    .insert(tag);
            }
        }
        // Each node on the first entity that uses it: surfaces first, then volumes.
        let mut node_entity: Vec<Option<(i32, u32)>> = vec![None; points.len()];
        for (&tag, e) in &surfaces {
            for &f in &e.elements {
                for &n in nodes.face(f) {
                    node_entity[n as usize].get_or_insert((2, tag));
                }
            }
        }
        for (&region, e) in &volumes {
            for &t in &e.elements {
                for &n in nodes.tet(t) {
                    node_entity[n as usize].get_or_insert((3, region));
                }
            }
        }
        let mut node_blocks: BTreeMap<(i32, u32), Vec<usize>> = BTreeMap::new();
        for (n, entity) in node_entity.iter().enumerate() {
            // A node no element uses goes with the first volume (it has no entity of its own).
            let entity = entity.unwrap_or((3, volumes.keys().next().copied().unwrap_or(1)));
            node_blocks.entry(entity).or_default().push(n);
        }
        Layout {
            surfaces,
            volumes,
            bounding,
            node_blocks,
        }
    }
}

/// The physical groups of a surface entity: its own, and its part's for a cut.
fn physicals(mesh: &TetMesh, id: u32) -> Vec<u32> {
    let group = mesh.tags.group_of(id);
    if group == id {
        vec![id]
    } else {
        vec![group, id]
    }
}

/// Writes Gmsh 4.1, ASCII or binary (`$PhysicalNames` stays text in both, as Gmsh
/// writes it). Node and element tags are 1-based: node `i` of the mesh is tag `i + 1`;
/// faces come first, then tets, as in the 2.2 file.
pub(super) fn write_msh41(
    path: &Path,
    mesh: &TetMesh,
    nodes: &ElementNodes,
    binary: bool,
    ids: GmshIds,
) -> Result<()> {
    let layout = Layout::new(mesh, nodes);
    let offset = ids.face_offset;
    write_atomic(path, |w| {
        if binary {
            w.write_all(b"$MeshFormat\n4.1 1 8\n")?;
            w.write_all(&1i32.to_le_bytes())?;
            w.write_all(b"\n$EndMeshFormat\n")?;
        } else {
            w.write_all(b"$MeshFormat\n4.1 0 8\n$EndMeshFormat\n")?;
        }
        write_physical_names(w, mesh, &layout, offset)?;
        let mut s = Section {
            out: w,
            binary,
            line_start: true,
        };
        s.entities(mesh, &layout, offset)?;
        s.nodes(&layout, &nodes.points)?;
        s.elements(mesh, nodes, &layout)
    })
}

/// `$PhysicalNames`: the face groups (tags and the parts cut faces are on), then
/// the regions; face groups' ids moved by `face_offset` (see [`GmshIds`]).
fn write_physical_names(
    w: &mut dyn Write,
    mesh: &TetMesh,
    layout: &Layout,
    face_offset: u32,
) -> std::io::Result<()> {
    let surface_groups: BTreeSet<u32> = layout
        .surfaces
        .keys()
        .flat_map(|&id| physicals(mesh, id))
        .collect();
    writeln!(
        w,
        "$PhysicalNames\n{}",
        surface_groups.len() + layout.volumes.len()
    )?;
    for &id in &surface_groups {
        let name = mesh
            .tags
            .face_name(id)
            .map_or_else(|| format!("face_{id}"), str::to_string);
        writeln!(w, "2 {} \"{name}\"", id + face_offset)?;
    }
    for &id in layout.volumes.keys() {
        let name = mesh
            .tags
            .region_name(id)
            .map_or_else(|| format!("region_{id}"), str::to_string);
        writeln!(w, "3 {id} \"{name}\"")?;
    }
    writeln!(w, "$EndPhysicalNames")
}

impl Section<'_> {
    /// Ends a section's data: a binary one with a newline before its end tag.
    fn close(&mut self, end_and_next: &[u8]) -> std::io::Result<()> {
        if self.binary {
            self.out.write_all(b"\n")?;
        }
        self.out.write_all(end_and_next)?;
        self.line_start = true;
        Ok(())
    }

    /// `$Entities`: bounding boxes, physical groups and, for volumes, the bounding
    /// surfaces.
    fn entities(
        &mut self,
        mesh: &TetMesh,
        layout: &Layout,
        face_offset: u32,
    ) -> std::io::Result<()> {
        self.out.write_all(b"$Entities\n")?;
        for count in [0, 0, layout.surfaces.len(), layout.volumes.len()] {
            self.size(count)?;
        }
        self.end_line()?;
        for (dim, entities) in [(2, &layout.surfaces), (3, &layout.volumes)] {
            for (&id, e) in entities {
                self.int(id as i32)?;
                for v in e.min.iter().chain(&e.max) {
                    self.double(*v)?;
                }
                let groups = if dim == 2 {
                    physicals(mesh, id)
                        .into_iter()
                        .map(|g| g + face_offset)
                        .collect()
                } else {
                    vec![id]
                };
                self.size(groups.len())?;
                for g in groups {
                    self.int(g as i32)?;
                }
                let bounds: Vec<u32> = if dim == 3 {
                    layout
                        .bounding
                        .get(&id)
                        .map(|b| b.iter().copied().collect())
                        .unwrap_or_default()
                } else {
                    Vec::new()
                };
                self.size(bounds.len())?;
                for b in bounds {
                    self.int(b as i32)?;
                }
                self.end_line()?;
            }
        }
        self.close(b"$EndEntities\n$Nodes\n")
    }

    /// `$Nodes`, one block per entity: the tags, then the coordinates.
    fn nodes(&mut self, layout: &Layout, points: &[[f64; 3]]) -> std::io::Result<()> {
        for v in [layout.node_blocks.len(), points.len(), 1, points.len()] {
            self.size(v)?;
        }
        self.end_line()?;
        for (&(dim, tag), nodes) in &layout.node_blocks {
            self.int(dim)?;
            self.int(tag as i32)?;
            self.int(0)?;
            self.size(nodes.len())?;
            self.end_line()?;
            for &n in nodes {
                self.size(n + 1)?;
                self.end_line()?;
            }
            for &n in nodes {
                for c in points[n] {
                    self.double(c)?;
                }
                self.end_line()?;
            }
        }
        self.close(b"$EndNodes\n$Elements\n")
    }

    /// `$Elements`: faces 1.., then tets, each numbered by its index; nodes in
    /// Gmsh's order.
    fn elements(
        &mut self,
        mesh: &TetMesh,
        nodes: &ElementNodes,
        layout: &Layout,
    ) -> std::io::Result<()> {
        let (triangle_type, tet_type, tet_order) = gmsh_types(nodes);
        let total = mesh.faces.len() + mesh.tets.len();
        for v in [
            layout.surfaces.len() + layout.volumes.len(),
            total,
            1,
            total,
        ] {
            self.size(v)?;
        }
        self.end_line()?;
        let identity: Vec<usize> = (0..nodes.per_face).collect();
        let element_nodes = |dim: i32, i: usize| -> Vec<u32> {
            if dim == 2 {
                identity.iter().map(|&k| nodes.face(i)[k]).collect()
            } else {
                tet_order.iter().map(|&k| nodes.tet(i)[k]).collect()
            }
        };
        for (dim, element_type, entities, first_tag) in [
            (2, triangle_type, &layout.surfaces, 1),
            (3, tet_type, &layout.volumes, mesh.faces.len() + 1),
        ] {
            for (&tag, e) in entities {
                self.int(dim)?;
                self.int(tag as i32)?;
                self.int(element_type)?;
                self.size(e.elements.len())?;
                self.end_line()?;
                for &i in &e.elements {
                    self.size(first_tag + i)?;
                    for n in element_nodes(dim, i) {
                        self.size(n as usize + 1)?;
                    }
                    self.end_line()?;
                }
            }
        }
        self.close(b"$EndElements\n")
    }
}
