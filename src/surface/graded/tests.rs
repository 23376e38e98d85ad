use super::*;

/// A unit-radius sphere from a subdivided octahedron, and a disc patch
/// (its upper cap) with the cap's border held.
fn sphere(levels: usize) -> (Vec<[f64; 3]>, Vec<[u32; 3]>) {
    let mut points: Vec<[f64; 3]> = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let mut tris: Vec<[u32; 3]> = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    for _ in 0..levels {
        let mut mid = std::collections::HashMap::new();
        let mut next = Vec::new();
        for t in &tris {
            let m = [0, 1, 2].map(|k| {
                let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                *mid.entry((a, b)).or_insert_with(|| {
                    let (pa, pb) = (points[a as usize], points[b as usize]);
                    let p = unit([0, 1, 2].map(|i| pa[i] + pb[i])).unwrap();
                    points.push(p);
                    points.len() as u32 - 1
                })
            });
            next.push([t[0], m[0], m[2]]);
            next.push([m[0], t[1], m[1]]);
            next.push([m[2], m[1], t[2]]);
            next.push([m[0], m[1], m[2]]);
        }
        tris = next;
    }
    (points, tris)
}

fn edge_lengths(points: &[[f64; 3]], tris: &[[u32; 3]]) -> Vec<f64> {
    tris.iter()
        .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
        .map(|(a, b)| norm(sub(points[a as usize], points[b as usize])))
        .collect()
}

fn closed_and_oriented(tris: &[[u32; 3]]) -> bool {
    let mut directed = std::collections::HashMap::new();
    for t in tris {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
        }
    }
    directed
        .iter()
        .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1))
}

#[test]
fn closed_sphere_follows_a_graded_size_and_stays_closed_on_the_sphere() {
    let (points, tris) = sphere(4);
    // Fine (0.1) at the north pole, coarse (0.4) at the south.
    let size: Vec<f64> = points.iter().map(|p| 0.25 - 0.15 * p[2]).collect();
    let held = vec![false; points.len()];
    let RemeshedPatch {
        points: out,
        triangles: out_tris,
        source: kept,
    } = remesh_patch(&points, &tris, &held, &size, 5);
    assert!(closed_and_oriented(&out_tris));
    assert!(kept.iter().all(Option::is_none));
    for p in &out {
        assert!((norm(*p) - 1.0).abs() < 0.02, "off the sphere: {p:?}");
    }
    let mean = |pred: &dyn Fn(f64) -> bool| {
        let l: Vec<f64> = out_tris
            .iter()
            .flat_map(|t| (0..3).map(move |k| (t[k], t[(k + 1) % 3])))
            .filter(|&(a, b)| pred(0.5 * (out[a as usize][2] + out[b as usize][2])))
            .map(|(a, b)| norm(sub(out[a as usize], out[b as usize])))
            .collect();
        l.iter().sum::<f64>() / l.len() as f64
    };
    let north = mean(&|z| z > 0.8);
    let south = mean(&|z| z < -0.8);
    assert!((0.08..0.16).contains(&north), "north {north}");
    assert!((0.3..0.5).contains(&south), "south {south}");
    let worst = out_tris
        .iter()
        .map(|t| min_angle_deg(t.map(|v| out[v as usize])))
        .fold(f64::INFINITY, f64::min);
    assert!(worst > 20.0, "worst angle {worst}");
}

#[test]
fn a_patch_keeps_its_held_border_and_coarsens_inside() {
    let (points, tris) = sphere(4);
    // The cap above z = 0.3: its border vertices are held.
    let keep: Vec<[u32; 3]> = tris
        .iter()
        .copied()
        .filter(|t| t.iter().all(|&v| points[v as usize][2] > 0.3))
        .collect();
    let held = vec![false; points.len()];
    let size = vec![0.3; points.len()];
    let RemeshedPatch {
        points: out,
        triangles: out_tris,
        source: kept,
    } = remesh_patch(&points, &keep, &held, &size, 5);
    let border = |tris: &[[u32; 3]]| -> BTreeSet<(u32, u32)> {
        let mut count = std::collections::HashMap::new();
        for t in tris {
            for k in 0..3 {
                let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                *count.entry((a, b)).or_insert(0) += 1;
            }
        }
        count
            .into_iter()
            .filter(|&(_, n)| n == 1)
            .map(|(e, _)| e)
            .collect()
    };
    let before = border(&keep);
    let after: BTreeSet<(u32, u32)> = border(&out_tris)
        .into_iter()
        .map(|(a, b)| {
            let (a, b) = (kept[a as usize].unwrap(), kept[b as usize].unwrap());
            (a.min(b), a.max(b))
        })
        .collect();
    assert_eq!(before, after);
    for (k, p) in kept.iter().zip(&out) {
        if let Some(k) = k {
            assert_eq!(points[*k as usize], *p);
        }
    }
    assert!(
        out_tris.len() * 2 < keep.len(),
        "{} of {}",
        out_tris.len(),
        keep.len()
    );
    let interior: Vec<f64> = edge_lengths(&out, &out_tris);
    let mean = interior.iter().sum::<f64>() / interior.len() as f64;
    assert!(mean > 0.15, "mean edge {mean}");
}
