//! MEDIT `.mesh` reader (ASCII): vertices, tets and their references as region ids.

use std::path::Path;

use super::{malformed, Soup};
use crate::error::{Error, Result};

/// Numbers per entry of the other MEDIT keywords a volume mesh may hold (for
/// skipping; references included).
fn entry_width(keyword: &str) -> Option<usize> {
    Some(match keyword {
        "Corners" | "Ridges" | "RequiredVertices" | "RequiredEdges" | "RequiredTriangles"
        | "RequiredTetrahedra" => 1,
        "NormalAtVertices" | "TangentAtVertices" => 2,
        "Edges" | "Normals" | "Tangents" => 3,
        "Triangles" => 4,
        "Quadrilaterals" => 5,
        "Prisms" | "TrianglesP2" => 7,
        "Hexahedra" => 9,
        "TetrahedraP2" => 11,
        _ => return None,
    })
}

/// The file's whitespace-separated words, comments (`#` to the end of the line) left out.
struct Words<'a> {
    path: &'a Path,
    words: Box<dyn Iterator<Item = &'a str> + 'a>,
}

impl Words<'_> {
    fn number(&mut self, keyword: &str) -> Result<f64> {
        self.words
            .next()
            .and_then(|t| t.parse::<f64>().ok())
            .ok_or_else(|| malformed(self.path, format!("expected a number in `{keyword}`")))
    }
    fn count(&mut self, keyword: &str) -> Result<usize> {
        let n = self.number(keyword)?;
        if n < 0.0 || n.fract() != 0.0 || n > 1e10 {
            return Err(malformed(self.path, format!("`{keyword}` count {n}")));
        }
        Ok(n as usize)
    }
    fn index(&mut self, keyword: &str) -> Result<u32> {
        let n = self.count(keyword)?;
        n.checked_sub(1).map(|i| i as u32).ok_or_else(|| {
            malformed(
                self.path,
                format!("vertex index 0 in `{keyword}` (they start at 1)"),
            )
        })
    }
}

pub(super) fn read(path: &Path, text: &str) -> Result<Soup> {
    let mut w = Words {
        path,
        words: Box::new(
            text.lines()
                .map(|l| l.split('#').next().unwrap_or(""))
                .flat_map(str::split_whitespace),
        ),
    };
    if w.words.next() != Some("MeshVersionFormatted") {
        return Err(malformed(
            path,
            "no `MeshVersionFormatted` header: not a MEDIT file",
        ));
    }
    w.number("MeshVersionFormatted")?;
    let mut soup = Soup::default();
    while let Some(keyword) = w.words.next() {
        match keyword {
            "End" => break,
            "Dimension" => {
                let d = w.number(keyword)?;
                if d != 3.0 {
                    return Err(Error::input(
                        path,
                        format!("is a {d}-dimensional MEDIT mesh"),
                        "give a 3-D tet mesh",
                    ));
                }
            }
            "Vertices" => {
                let n = w.count(keyword)?;
                soup.points.reserve(n.min(text.len()));
                for _ in 0..n {
                    soup.points
                        .push([w.number(keyword)?, w.number(keyword)?, w.number(keyword)?]);
                    w.number(keyword)?;
                }
            }
            "Tetrahedra" => {
                let n = w.count(keyword)?;
                for _ in 0..n {
                    soup.tets.push([
                        w.index(keyword)?,
                        w.index(keyword)?,
                        w.index(keyword)?,
                        w.index(keyword)?,
                    ]);
                    soup.regions.push(w.count(keyword)? as u32);
                }
            }
            other => {
                let width = entry_width(other)
                    .ok_or_else(|| malformed(path, format!("unknown MEDIT keyword `{other}`")))?;
                let n = w.count(other)?;
                for _ in 0..n * width {
                    w.number(other)?;
                }
            }
        }
    }
    Ok(soup)
}
