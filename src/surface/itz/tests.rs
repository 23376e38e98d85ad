use super::*;

#[test]
fn a_prism_and_its_neighbours_cut_their_shared_quads_alike() {
    // Two prisms sharing the side (1, 2) / (4, 5) in either numbering, and the
    // quad's triangles as a wall strip gets them: the same diagonal each time.
    let diagonal =
        |tets: Vec<[u32; 4]>, a: u32, b: u32| tets.iter().any(|t| t.contains(&a) && t.contains(&b));
    for (p, q) in [
        ([0, 1, 2, 10, 11, 12], [3, 2, 1, 13, 12, 11]),
        ([7, 1, 2, 3, 11, 5], [0, 2, 1, 6, 5, 11]),
    ] {
        let (tp, tq): (Vec<_>, Vec<_>) = (
            ItzShell::prism_tets(p).collect(),
            ItzShell::prism_tets(q).collect(),
        );
        assert_eq!(tp.len(), 3);
        let (b, c, e, f) = (p[1], p[2], p[4], p[5]);
        let one = diagonal(tp.clone(), b, f);
        assert_ne!(one, diagonal(tp, c, e), "one diagonal per quad");
        assert_eq!(one, diagonal(tq, b, f), "both prisms cut the quad alike");
        let strip = ItzShell::quad_triangles([b, c, f, e]);
        let strip_has = |x: u32, y: u32| strip.iter().all(|t| t.contains(&x) && t.contains(&y));
        assert_eq!(one, strip_has(b, f));
    }
}

#[test]
fn a_prism_whose_offset_gave_up_is_a_pyramid_or_a_tet() {
    let pts: Vec<[f64; 3]> = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 0.1],
        [1.0, 0.0, 0.1],
        [0.0, 1.0, 0.1],
    ];
    let full = prism_volume(&pts, [0, 1, 2, 3, 4, 5]);
    assert!((full - 0.05).abs() < 1e-12, "{full}");
    assert!(prism_is_positive(&pts, [0, 1, 2, 3, 4, 5]));
    // Corner 0 held: a pyramid, a third of the prism less... of volume 0.5 * 0.1 * 2/3.
    let pyramid: Vec<_> = ItzShell::prism_tets([0, 1, 2, 0, 4, 5]).collect();
    assert_eq!(pyramid.len(), 2);
    assert!((prism_volume(&pts, [0, 1, 2, 0, 4, 5]) - 0.1 / 3.0).abs() < 1e-12);
    assert!(prism_is_positive(&pts, [0, 1, 2, 0, 4, 5]));
    let tet: Vec<_> = ItzShell::prism_tets([0, 1, 2, 0, 1, 5]).collect();
    assert_eq!(tet.len(), 1);
    assert!(prism_is_positive(&pts, [0, 1, 2, 0, 1, 5]));
    // An offset through the particle face folds the prism.
    let mut folded = pts.clone();
    folded[4] = [1.0, 0.0, -0.1];
    assert!(!prism_is_positive(&folded, [0, 1, 2, 3, 4, 5]));
}
