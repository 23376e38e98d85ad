//! Gmsh reader: 2.2 ASCII and 4.1 ASCII or binary. Tets of any order (the first four
//! nodes are the corners); region id = the element's physical tag (2.2: the first
//! tag; 4.1: the first physical tag of its volume entity, else the entity tag).

use std::collections::HashMap;
use std::path::Path;

use super::{malformed, NodeIds, Soup};
use crate::error::{Error, Result};

/// Gmsh element types whose first four nodes are a tet's corners.
const TET_TYPES: [i32; 5] = [4, 11, 29, 30, 31];

/// Nodes per element for the types a 4.1 binary file may hold (for skipping).
fn nodes_per_element(element_type: i32) -> Option<usize> {
    Some(match element_type {
        15 => 1,
        1 => 2,
        2 | 8 => 3,
        3 | 4 | 26 => 4,
        7 | 27 => 5,
        6 | 9 | 28 => 6,
        5 | 16 => 8,
        10 | 20 => 9,
        11 | 21 => 10,
        22 => 12,
        19 => 13,
        14 => 14,
        18 | 23 | 24 => 15,
        13 => 18,
        17 | 29 => 20,
        25 => 21,
        12 => 27,
        30 => 35,
        31 => 56,
        _ => return None,
    })
}

/// A position in the file with ASCII-token and little-endian binary reads.
struct Cursor<'a> {
    path: &'a Path,
    data: &'a [u8],
    pos: usize,
    binary: bool,
}

impl<'a> Cursor<'a> {
    fn err(&self, what: &str) -> Error {
        malformed(self.path, format!("{what} (at byte {})", self.pos))
    }

    fn skip_space(&mut self) {
        while self.pos < self.data.len() && self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
    }

    /// The rest of the current line, trimmed; moves past its end.
    fn line(&mut self) -> &'a str {
        self.skip_space();
        let start = self.pos;
        while self.pos < self.data.len() && self.data[self.pos] != b'\n' {
            self.pos += 1;
        }
        let line = &self.data[start..self.pos];
        self.pos = (self.pos + 1).min(self.data.len());
        std::str::from_utf8(line).unwrap_or("").trim()
    }

    fn token(&mut self) -> Result<&'a str> {
        self.skip_space();
        let start = self.pos;
        while self.pos < self.data.len() && !self.data[self.pos].is_ascii_whitespace() {
            self.pos += 1;
        }
        if start == self.pos {
            return Err(self.err("unexpected end of file"));
        }
        std::str::from_utf8(&self.data[start..self.pos]).map_err(|_| self.err("not text"))
    }

    fn bytes<const N: usize>(&mut self) -> Result<[u8; N]> {
        let end = self.pos + N;
        let chunk = self
            .data
            .get(self.pos..end)
            .ok_or_else(|| self.err("unexpected end of binary data"))?;
        self.pos = end;
        Ok(chunk.try_into().expect("slice of N bytes"))
    }

    fn size(&mut self) -> Result<usize> {
        if self.binary {
            Ok(u64::from_le_bytes(self.bytes()?) as usize)
        } else {
            self.token()?
                .parse()
                .map_err(|_| self.err("expected a count"))
        }
    }

    fn int(&mut self) -> Result<i64> {
        if self.binary {
            Ok(i64::from(i32::from_le_bytes(self.bytes()?)))
        } else {
            self.token()?
                .parse()
                .map_err(|_| self.err("expected an integer"))
        }
    }

    fn double(&mut self) -> Result<f64> {
        if self.binary {
            Ok(f64::from_le_bytes(self.bytes()?))
        } else {
            self.token()?
                .parse()
                .map_err(|_| self.err("expected a number"))
        }
    }

    /// Moves past `$End<name>`.
    fn end_section(&mut self, name: &str) -> Result<()> {
        let marker = format!("$End{name}");
        let rest = &self.data[self.pos..];
        let at = rest
            .windows(marker.len())
            .position(|w| w == marker.as_bytes())
            .ok_or_else(|| self.err(&format!("{marker} missing")))?;
        self.pos += at + marker.len();
        Ok(())
    }
}

/// A count from the file, bounded by what the file could hold, before allocating.
fn bounded(c: &Cursor, n: usize) -> Result<usize> {
    if n > c.data.len() {
        return Err(c.err(&format!("a count of {n} is larger than the file")));
    }
    Ok(n)
}

pub(super) fn read(path: &Path, data: &[u8]) -> Result<Soup> {
    let mut c = Cursor {
        path,
        data,
        pos: 0,
        binary: false,
    };
    if c.line() != "$MeshFormat" {
        return Err(malformed(path, "no $MeshFormat header: not a Gmsh file"));
    }
    let header: Vec<&str> = c.line().split_whitespace().collect();
    let (version, file_type) = match header[..] {
        [v, t, _] => (v, t),
        _ => {
            return Err(malformed(
                path,
                "the $MeshFormat line is not `version type size`",
            ))
        }
    };
    let major = version.split('.').next().unwrap_or("");
    c.binary = file_type == "1";
    if c.binary {
        if major != "4" {
            return Err(Error::input(
                path,
                format!("is a binary Gmsh {version} file"),
                "re-save it as Gmsh 2.2 ASCII or 4.1 (ASCII or binary)",
            ));
        }
        let one = i32::from_le_bytes(c.bytes()?);
        if one != 1 {
            return Err(malformed(
                path,
                "binary endianness mark is not 1 (big-endian file?)",
            ));
        }
    }
    if major != "2" && major != "4" {
        return Err(Error::input(
            path,
            format!("is Gmsh format {version}"),
            "re-save it as Gmsh 2.2 or 4.1",
        ));
    }
    c.end_section("MeshFormat")?;

    let mut soup = Soup::default();
    let mut nodes = NodeIds::default();
    let mut volume_physical: HashMap<i64, i64> = HashMap::new();
    loop {
        let line = c.line();
        if line.is_empty() && c.pos >= c.data.len() {
            break;
        }
        let Some(name) = line.strip_prefix('$') else {
            continue;
        };
        let name = name.to_string();
        match (name.as_str(), major) {
            ("PhysicalNames", _) => {
                // ASCII in binary files too.
                let n: usize = c
                    .line()
                    .parse()
                    .map_err(|_| c.err("expected the number of physical names"))?;
                for _ in 0..bounded(&c, n)? {
                    let line = c.line();
                    let mut parts = line.splitn(3, char::is_whitespace);
                    let dim = parts.next().unwrap_or("");
                    let tag: Option<u32> = parts.next().and_then(|t| t.parse().ok());
                    let label = parts.next().unwrap_or("").trim().trim_matches('"');
                    if let (Some(tag), "3") = (tag, dim) {
                        soup.names.push((tag, label.to_string()));
                    }
                }
            }
            ("Entities", "4") => volume_physical = entities(&mut c)?,
            ("Nodes", "2") => {
                let n = c.size()?;
                soup.points.reserve(bounded(&c, n)?);
                for i in 0..n {
                    let id = c.int()?;
                    nodes.insert(id, i);
                    soup.points.push([c.double()?, c.double()?, c.double()?]);
                }
            }
            ("Nodes", _) => nodes_41(&mut c, &mut soup, &mut nodes)?,
            ("Elements", "2") => {
                let n = c.size()?;
                for _ in 0..bounded(&c, n)? {
                    if let Some((corners, region)) = element_22(&mut c)? {
                        soup.tets.push(corner_indices(path, &nodes, &corners)?);
                        soup.regions.push(region as u32);
                    }
                }
            }
            ("Elements", _) => elements_41(&mut c, &mut soup, &nodes, &volume_physical)?,
            _ => {}
        }
        c.end_section(&name)?;
    }
    Ok(soup)
}

fn corner_indices(path: &Path, nodes: &NodeIds, ids: &[i64]) -> Result<[u32; 4]> {
    Ok([
        nodes.index(path, ids[0])?,
        nodes.index(path, ids[1])?,
        nodes.index(path, ids[2])?,
        nodes.index(path, ids[3])?,
    ])
}

/// The 4.1 `$Entities` section: volume entity tag -> its first physical tag.
fn entities(c: &mut Cursor) -> Result<HashMap<i64, i64>> {
    let counts = [c.size()?, c.size()?, c.size()?, c.size()?];
    let mut physical = HashMap::new();
    for (dim, &count) in counts.iter().enumerate() {
        for _ in 0..bounded(c, count)? {
            let tag = c.int()?;
            // A point has x y z; curves, surfaces and volumes a bounding box.
            for _ in 0..if dim == 0 { 3 } else { 6 } {
                c.double()?;
            }
            let n_physical = c.size()?;
            let mut first = None;
            for _ in 0..bounded(c, n_physical)? {
                let p = c.int()?;
                first.get_or_insert(p);
            }
            if dim > 0 {
                let n_bounding = c.size()?;
                for _ in 0..bounded(c, n_bounding)? {
                    c.int()?;
                }
            }
            if dim == 3 {
                if let Some(p) = first {
                    physical.insert(tag, p);
                }
            }
        }
    }
    Ok(physical)
}

/// One Gmsh 2.2 element line: a tet's corner node ids and its region (the
/// physical tag, or the elementary one where that is 0); None for other elements.
fn element_22(c: &mut Cursor) -> Result<Option<([i64; 4], i64)>> {
    let fields: Vec<i64> = c
        .line()
        .split_whitespace()
        .map(|t| t.parse().map_err(|_| c.err("expected an integer")))
        .collect::<Result<_>>()?;
    let (kind, ntags) = match fields[..] {
        [_, kind, ntags, ..] => (kind, ntags),
        _ => return Err(c.err("an element line is too short")),
    };
    let ntags = usize::try_from(ntags)
        .ok()
        .filter(|&n| n <= fields.len())
        .ok_or_else(|| c.err("an element's tag count is not that of its line"))?;
    if !TET_TYPES.contains(&(kind as i32)) {
        return Ok(None);
    }
    let tags = fields.get(3..3 + ntags).unwrap_or(&[]);
    let corners = fields
        .get(3 + ntags..3 + ntags + 4)
        .ok_or_else(|| c.err("a tet line has fewer than four nodes"))?;
    let region = tags.iter().copied().find(|&t| t > 0).unwrap_or(0);
    Ok(Some((
        [corners[0], corners[1], corners[2], corners[3]],
        region,
    )))
}

fn nodes_41(c: &mut Cursor, soup: &mut Soup, nodes: &mut NodeIds) -> Result<()> {
    let blocks = c.size()?;
    let total = c.size()?;
    c.size()?;
    c.size()?;
    soup.points.reserve(bounded(c, total)?);
    for _ in 0..bounded(c, blocks)? {
        let dim = c.int()?;
        c.int()?;
        let parametric = c.int()? != 0;
        let n = c.size()?;
        let n = bounded(c, n)?;
        let base = soup.points.len();
        for i in 0..n {
            let id = if c.binary { c.size()? as i64 } else { c.int()? };
            nodes.insert(id, base + i);
        }
        for _ in 0..n {
            soup.points.push([c.double()?, c.double()?, c.double()?]);
            if parametric {
                for _ in 0..dim.clamp(0, 3) {
                    c.double()?;
                }
            }
        }
    }
    Ok(())
}

fn elements_41(
    c: &mut Cursor,
    soup: &mut Soup,
    nodes: &NodeIds,
    volume_physical: &HashMap<i64, i64>,
) -> Result<()> {
    let blocks = c.size()?;
    c.size()?;
    c.size()?;
    c.size()?;
    for _ in 0..bounded(c, blocks)? {
        let dim = c.int()?;
        let entity = c.int()?;
        let kind = c.int()? as i32;
        let n = c.size()?;
        let n = bounded(c, n)?;
        let per = nodes_per_element(kind)
            .ok_or_else(|| c.err(&format!("unknown Gmsh element type {kind}")))?;
        let is_tet = dim == 3 && TET_TYPES.contains(&kind);
        let region = volume_physical.get(&entity).copied().unwrap_or(entity) as u32;
        let mut ids = vec![0i64; per];
        for _ in 0..n {
            if c.binary {
                c.size()?;
                for id in ids.iter_mut() {
                    *id = c.size()? as i64;
                }
            } else {
                c.int()?;
                for id in ids.iter_mut() {
                    *id = c.int()?;
                }
            }
            if is_tet {
                soup.tets.push(corner_indices(c.path, nodes, &ids)?);
                soup.regions.push(region);
            }
        }
    }
    Ok(())
}
