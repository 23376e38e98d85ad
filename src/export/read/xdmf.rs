//! XDMF reader (heavy data in HDF5, or inline XML numbers): the tet grid's geometry
//! and topology, and region ids from a cell attribute of that grid (meshio's layout)
//! or from a separate tag grid over the same tets (dolfinx's `write_meshtags`,
//! tomomesh's `cell_tags`), matched by vertices. Names from tomomesh's `regions`
//! `Information`.

use std::collections::HashMap;
use std::path::Path;

use super::{malformed, Soup};
use crate::error::{Error, Result};

/// An XML element: name, attributes, children and text (enough of XML for XDMF).
#[derive(Default, Debug)]
struct Element {
    name: String,
    attrs: Vec<(String, String)>,
    children: Vec<Element>,
    text: String,
}

impl Element {
    fn attr(&self, key: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
    fn child(&self, name: &str) -> Option<&Element> {
        self.children.iter().find(|c| c.name == name)
    }
    fn all<'a>(&'a self, name: &str, out: &mut Vec<&'a Element>) {
        if self.name == name {
            out.push(self);
        }
        for c in &self.children {
            c.all(name, out);
        }
    }
}

fn unescape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find('&') {
        out.push_str(&rest[..i]);
        let tail = &rest[i..];
        let Some(end) = tail.find(';') else {
            out.push_str(tail);
            return out;
        };
        let entity = &tail[1..end];
        let decoded = match entity {
            "amp" => Some('&'),
            "quot" => Some('"'),
            "apos" => Some('\''),
            "lt" => Some('<'),
            "gt" => Some('>'),
            e => e
                .strip_prefix("#x")
                .and_then(|h| u32::from_str_radix(h, 16).ok())
                .or_else(|| e.strip_prefix('#').and_then(|d| d.parse().ok()))
                .and_then(char::from_u32),
        };
        match decoded {
            Some(c) => out.push(c),
            None => out.push_str(&tail[..=end]),
        }
        rest = &tail[end + 1..];
    }
    out.push_str(rest);
    out
}

/// Parses the document into its root element.
fn parse_xml(path: &Path, text: &str) -> Result<Element> {
    let mut stack: Vec<Element> = vec![Element::default()];
    let mut rest = text;
    while let Some(lt) = rest.find('<') {
        stack
            .last_mut()
            .unwrap()
            .text
            .push_str(&unescape(&rest[..lt]));
        rest = &rest[lt..];
        let skip_to = |rest: &str, end: &str| rest.find(end).map(|i| i + end.len());
        if rest.starts_with("<!--") {
            rest =
                &rest[skip_to(rest, "-->").ok_or_else(|| malformed(path, "unclosed comment"))?..];
            continue;
        }
        if rest.starts_with("<?") || rest.starts_with("<!") {
            rest = &rest
                [skip_to(rest, ">").ok_or_else(|| malformed(path, "unclosed declaration"))?..];
            continue;
        }
        let gt = rest
            .find('>')
            .ok_or_else(|| malformed(path, "unclosed tag"))?;
        let tag = &rest[1..gt];
        rest = &rest[gt + 1..];
        if let Some(name) = tag.strip_prefix('/') {
            let done = stack
                .pop()
                .filter(|e| e.name == name.trim())
                .ok_or_else(|| {
                    malformed(path, format!("unexpected closing tag </{}>", name.trim()))
                })?;
            stack
                .last_mut()
                .ok_or_else(|| malformed(path, "closing tag without an opening one"))?
                .children
                .push(done);
            continue;
        }
        let self_closing = tag.ends_with('/');
        let tag = tag.trim_end_matches('/');
        let name_end = tag.find(char::is_whitespace).unwrap_or(tag.len());
        let mut element = Element {
            name: tag[..name_end].to_string(),
            ..Element::default()
        };
        let mut attrs = &tag[name_end..];
        while let Some(eq) = attrs.find('=') {
            let key = attrs[..eq].trim().to_string();
            let after = attrs[eq + 1..].trim_start();
            let quote = after.chars().next().filter(|c| *c == '"' || *c == '\'');
            let Some(quote) = quote else {
                return Err(malformed(path, format!("attribute {key} without quotes")));
            };
            let close = after[1..]
                .find(quote)
                .ok_or_else(|| malformed(path, format!("attribute {key} not closed")))?;
            element.attrs.push((key, unescape(&after[1..1 + close])));
            attrs = &after[close + 2..];
        }
        if self_closing {
            stack.last_mut().unwrap().children.push(element);
        } else {
            stack.push(element);
        }
    }
    if stack.len() != 1 {
        return Err(malformed(path, "the XML ends inside an element"));
    }
    Ok(stack.pop().unwrap())
}

/// The numbers of a `DataItem`, from HDF5 (`file.h5:/dataset`) or inline.
fn data_item(path: &Path, item: &Element) -> Result<Vec<f64>> {
    let text = item.text.trim();
    if item.attr("Format") == Some("HDF") {
        let (file, dataset) = text.rsplit_once(':').ok_or_else(|| {
            malformed(path, format!("HDF reference `{text}` is not file:/dataset"))
        })?;
        let h5 = path.parent().unwrap_or(Path::new(".")).join(file);
        let read = || -> hdf5::Result<Vec<f64>> {
            let d = hdf5::File::open(&h5)?.dataset(dataset)?;
            match d.read_raw::<f64>() {
                Ok(v) => Ok(v),
                Err(_) => Ok(d.read_raw::<i64>()?.into_iter().map(|v| v as f64).collect()),
            }
        };
        return read().map_err(|e| {
            Error::input(
                &h5,
                format!(
                    "cannot read {dataset} that {} refers to: {e}",
                    path.display()
                ),
                "keep the .h5 file beside the .xdmf file",
            )
        });
    }
    text.split_whitespace()
        .map(|t| {
            t.parse()
                .map_err(|_| malformed(path, format!("`{t}` in a DataItem")))
        })
        .collect()
}

fn is_tet_topology(t: &Element) -> bool {
    matches!(
        t.attr("TopologyType")
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("tetrahedron" | "tetrahedron_10")
    )
}

fn nodes_per_cell(t: &Element) -> usize {
    match t
        .attr("TopologyType")
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("tetrahedron_10") => 10,
        _ => 4,
    }
}

fn cell_attribute(grid: &Element) -> Option<&Element> {
    let cells: Vec<&Element> = grid
        .children
        .iter()
        .filter(|c| c.name == "Attribute" && c.attr("Center") == Some("Cell"))
        .collect();
    super::vtu::REGION_ARRAYS
        .iter()
        .find_map(|n| cells.iter().copied().find(|c| c.attr("Name") == Some(n)))
        .or(cells.first().copied())
}

fn sorted_key(tet: &[u32; 4]) -> [u32; 4] {
    let mut k = *tet;
    k.sort_unstable();
    k
}

pub(super) fn read(path: &Path, text: &str) -> Result<Soup> {
    let root = parse_xml(path, text)?;
    let mut grids = Vec::new();
    root.all("Grid", &mut grids);
    let tet_grids: Vec<&Element> = grids
        .iter()
        .copied()
        .filter(|g| g.child("Topology").is_some_and(is_tet_topology))
        .collect();
    let mesh_grid = tet_grids
        .iter()
        .copied()
        .find(|g| {
            g.child("Geometry")
                .and_then(|geo| geo.child("DataItem"))
                .is_some()
        })
        .ok_or_else(|| {
            Error::input(
                path,
                "has no grid of tetrahedra with its own geometry",
                "give a tet mesh written as XDMF (by tomomesh, dolfinx or meshio)",
            )
        })?;
    let geometry = mesh_grid.child("Geometry").unwrap();
    if geometry.attr("GeometryType").is_some_and(|t| t != "XYZ") {
        return Err(Error::input(
            path,
            "geometry is not XYZ",
            "write the points as XYZ",
        ));
    }
    let coords = data_item(path, geometry.child("DataItem").unwrap())?;
    let mut soup = Soup {
        points: coords.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        ..Soup::default()
    };
    let topology = mesh_grid.child("Topology").unwrap();
    let per = nodes_per_cell(topology);
    let cells = data_item(
        path,
        topology
            .child("DataItem")
            .ok_or_else(|| malformed(path, "topology without data"))?,
    )?;
    soup.tets = cells
        .chunks_exact(per)
        .map(|c| [c[0] as u32, c[1] as u32, c[2] as u32, c[3] as u32])
        .collect();
    soup.regions = vec![1; soup.tets.len()];
    let values_of = |attribute: &Element| -> Result<Vec<f64>> {
        data_item(
            path,
            attribute
                .child("DataItem")
                .ok_or_else(|| malformed(path, "attribute without data"))?,
        )
    };
    if let Some(attribute) = cell_attribute(mesh_grid) {
        let values = values_of(attribute)?;
        if values.len() != soup.tets.len() {
            return Err(malformed(
                path,
                "the cell attribute's length is not the tet count",
            ));
        }
        soup.regions = values.iter().map(|v| v.max(0.0) as u32).collect();
    } else if let Some(tags) = tet_grids
        .iter()
        .copied()
        .filter(|g| !std::ptr::eq(*g, mesh_grid) && cell_attribute(g).is_some())
        .max_by_key(|g| g.attr("Name") == Some("cell_tags"))
    {
        let tag_topology = tags.child("Topology").unwrap();
        let rows = data_item(
            path,
            tag_topology
                .child("DataItem")
                .ok_or_else(|| malformed(path, "topology without data"))?,
        )?;
        let values = values_of(cell_attribute(tags).unwrap())?;
        let index: HashMap<[u32; 4], usize> = soup
            .tets
            .iter()
            .enumerate()
            .map(|(i, t)| (sorted_key(t), i))
            .collect();
        let per_tag = nodes_per_cell(tag_topology);
        for (row, value) in rows.chunks_exact(per_tag).zip(&values) {
            let key = sorted_key(&[row[0] as u32, row[1] as u32, row[2] as u32, row[3] as u32]);
            if let Some(&i) = index.get(&key) {
                soup.regions[i] = value.max(0.0) as u32;
            }
        }
        if let Some(info) = tags
            .children
            .iter()
            .find(|c| c.name == "Information" && c.attr("Name") == Some("regions"))
        {
            let table = info
                .attr("Value")
                .map(str::to_string)
                .unwrap_or_else(|| info.text.clone());
            soup.names = table
                .lines()
                .filter_map(|l| {
                    let (id, name) = l.trim().split_once(' ')?;
                    Some((id.parse().ok()?, name.to_string()))
                })
                .collect();
        }
    }
    Ok(soup)
}
