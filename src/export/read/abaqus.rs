//! Abaqus / CalculiX `.inp` reader: `*NODE`, tet `*ELEMENT`s (C3D4, C3D10 and their
//! variants: the first four nodes are the corners) and element sets as regions.
//!
//! Regions, in order of preference: element sets named `matrix` and `particle_<l>`
//! (tomomesh's names, ids 1 and l); else the sets of `*SOLID SECTION`s; else the
//! `ELSET=` of each `*ELEMENT` block; else one region. Those ids count from 1.

use std::collections::HashMap;
use std::path::Path;

use super::{malformed, NodeIds, Soup};
use crate::error::Result;

/// A keyword line: the keyword upper-cased and its `KEY=value` parameters.
struct Keyword {
    name: String,
    params: HashMap<String, String>,
}

fn keyword(line: &str) -> Keyword {
    let mut parts = line[1..].split(',');
    let name = parts.next().unwrap_or("").trim().to_ascii_uppercase();
    let params = parts
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            (k.trim().to_ascii_uppercase(), v.trim().to_string())
        })
        .collect();
    Keyword { name, params }
}

fn integers(path: &Path, line: &str) -> Result<Vec<i64>> {
    line.split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| {
            t.parse()
                .map_err(|_| malformed(path, format!("`{t}` is not an integer in `{line}`")))
        })
        .collect()
}

pub(super) fn read(path: &Path, text: &str) -> Result<Soup> {
    let mut soup = Soup::default();
    let mut nodes = NodeIds::default();
    // Element id -> index in `soup.tets`.
    let mut element_index: HashMap<i64, usize> = HashMap::new();
    // Element sets in order of definition, with their members (element ids).
    let mut sets: Vec<(String, Vec<i64>)> = Vec::new();
    let mut block_sets: Vec<String> = Vec::new();
    let mut section_sets: Vec<String> = Vec::new();

    enum Data {
        None,
        Nodes,
        Tets,
        Set { generate: bool },
    }
    let mut data = Data::None;
    let mut pending: Vec<i64> = Vec::new();
    let mut per_element = 4;
    for raw in text.lines() {
        let line = raw.trim();
        if line.is_empty() || line.starts_with("**") {
            continue;
        }
        if line.starts_with('*') {
            let k = keyword(line);
            data = match k.name.as_str() {
                "NODE" => Data::Nodes,
                "ELEMENT" => {
                    let kind = k
                        .params
                        .get("TYPE")
                        .cloned()
                        .unwrap_or_default()
                        .to_ascii_uppercase();
                    let set = k.params.get("ELSET").cloned();
                    if kind.starts_with("C3D4") || kind.starts_with("C3D10") {
                        per_element = if kind.starts_with("C3D10") { 10 } else { 4 };
                        if let Some(set) = set {
                            block_sets.push(set.clone());
                            sets.push((set, Vec::new()));
                        } else {
                            sets.push((String::new(), Vec::new()));
                        }
                        Data::Tets
                    } else {
                        Data::None
                    }
                }
                "ELSET" => {
                    let name = k.params.get("ELSET").cloned().unwrap_or_default();
                    sets.push((name, Vec::new()));
                    Data::Set {
                        generate: k.params.contains_key("GENERATE"),
                    }
                }
                "SOLID SECTION" => {
                    if let Some(set) = k.params.get("ELSET") {
                        section_sets.push(set.clone());
                    }
                    Data::None
                }
                _ => Data::None,
            };
            pending.clear();
            continue;
        }
        match data {
            Data::None => {}
            Data::Nodes => {
                let (id, p) = node_line(path, line)?;
                nodes.insert(id, soup.points.len());
                soup.points.push(p);
            }
            Data::Tets => {
                // An element may continue on the next line after a trailing comma.
                pending.extend(integers(path, line)?);
                if line.ends_with(',') || pending.len() < per_element + 1 {
                    continue;
                }
                let id = pending[0];
                let corners = [1, 2, 3, 4].map(|k| pending[k]);
                let mut tet = [0u32; 4];
                for (slot, &c) in tet.iter_mut().zip(&corners) {
                    *slot = nodes.index(path, c)?;
                }
                element_index.insert(id, soup.tets.len());
                soup.tets.push(tet);
                sets.last_mut().expect("a block set").1.push(id);
                pending.clear();
            }
            Data::Set { generate } => {
                set_line(path, line, &mut sets, generate)?;
            }
        }
    }

    assign_regions(
        &mut soup,
        &sets,
        (&section_sets, &block_sets),
        &element_index,
    );
    Ok(soup)
}

/// A `*NODE` data line: the node's id and coordinates.
fn node_line(path: &Path, line: &str) -> Result<(i64, [f64; 3])> {
    let f: Vec<&str> = line.split(',').map(str::trim).collect();
    let parsed: Option<(i64, [f64; 3])> = (|| {
        Some((
            f.first()?.parse().ok()?,
            [
                f.get(1)?.parse().ok()?,
                f.get(2)?.parse().ok()?,
                f.get(3)?.parse().ok()?,
            ],
        ))
    })();
    parsed.ok_or_else(|| malformed(path, format!("node line `{line}`")))
}

/// An `*ELSET` data line, its members added to the last set of `sets`: element
/// ids or names of sets defined before, or with `generate` a range.
fn set_line(
    path: &Path,
    line: &str,
    sets: &mut [(String, Vec<i64>)],
    generate: bool,
) -> Result<()> {
    let mut values = Vec::new();
    for token in line.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        match token.parse::<i64>() {
            Ok(v) => values.push(v),
            Err(_) => {
                let (_, members) = sets
                    .iter()
                    .find(|(n, _)| n.eq_ignore_ascii_case(token))
                    .ok_or_else(|| {
                        malformed(path, format!("`{token}` in `{line}` is neither an element nor a set defined before"))
                    })?;
                values.extend(members.iter().copied());
            }
        }
    }
    let members = &mut sets.last_mut().expect("a set").1;
    if generate {
        let (a, b, step) = match values[..] {
            [a, b] => (a, b, 1),
            [a, b, s] if s > 0 => (a, b, s),
            _ => return Err(malformed(path, format!("GENERATE line `{line}`"))),
        };
        members.extend((a..=b).step_by(step as usize));
    } else {
        members.extend(values);
    }
    Ok(())
}

/// Each tet's region: from the sets named `matrix` and `particle_<l>` when there
/// are any, else one region per section's (or else per element block's) set, in
/// order; the first chosen set holding an element decides.
fn assign_regions(
    soup: &mut Soup,
    sets: &[(String, Vec<i64>)],
    (section_sets, block_sets): (&[String], &[String]),
    element_index: &HashMap<i64, usize>,
) {
    let region_of_name = |name: &str| -> Option<u32> {
        let lower = name.to_ascii_lowercase();
        if lower == "matrix" {
            return Some(1);
        }
        lower.strip_prefix("particle_")?.parse().ok()
    };
    let named: Vec<(u32, &String)> = sets
        .iter()
        .filter_map(|(n, _)| Some((region_of_name(n)?, n)))
        .collect();
    let chosen: Vec<(u32, String)> = if !named.is_empty() {
        named.iter().map(|(id, n)| (*id, (*n).clone())).collect()
    } else {
        let list = if !section_sets.is_empty() {
            &section_sets
        } else {
            &block_sets
        };
        list.iter()
            .enumerate()
            .map(|(i, n)| (i as u32 + 1, n.clone()))
            .collect()
    };
    soup.regions = vec![if chosen.is_empty() { 1 } else { 0 }; soup.tets.len()];
    // The first chosen set holding an element decides its region.
    for (id, name) in chosen.iter().rev() {
        for (set_name, members) in sets {
            if set_name.eq_ignore_ascii_case(name) {
                for m in members {
                    if let Some(&i) = element_index.get(m) {
                        soup.regions[i] = *id;
                    }
                }
            }
        }
    }
    soup.names = chosen;
    if soup.names.is_empty() {
        soup.names.push((1, "all".into()));
    }
}
