use super::*;

fn work<'a>(points: &'a mut Vec<[f64; 3]>, tets: Vec<[u32; 4]>, tags: &'a TagTable) -> Work<'a> {
    let mut star = vec![Vec::new(); points.len()];
    for (t, tet) in tets.iter().enumerate() {
        for &v in tet {
            star[v as usize].push(t as u32);
        }
    }
    Work {
        origin: points.clone(),
        slide_limit: vec![f64::NAN; points.len()],
        sample: None,
        slide: true,
        max_change: 0.002,
        surface_moves: 0,
        alive: vec![true; tets.len()],
        region: vec![1; tets.len()],
        points,
        tets,
        star,
        faces: FaceMap::new(),
        tags,
        region_volume: vec![1.0; 2],
        region_change: vec![0.0; 2],
        region_tets: vec![0, 10],
        frozen: None,
        itz_particle: None,
    }
}

fn live(w: &Work<'_>) -> Vec<f64> {
    (0..w.tets.len())
        .filter(|&t| w.alive[t])
        .map(|t| w.q(t))
        .collect()
}

/// A flat bipyramid over the triangle abc, apexes `h` above and below.
fn bipyramid(h: f64) -> Vec<[f64; 3]> {
    vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.5, 0.866, 0.0],
        [0.5, 0.289, h],
        [0.5, 0.289, -h],
    ]
}

#[test]
fn a_flat_pair_becomes_three_tets_around_the_apex_edge() {
    let mut points = bipyramid(0.1);
    let tags = TagTable::default();
    let mut w = work(&mut points, vec![[0, 1, 2, 3], [0, 2, 1, 4]], &tags);
    let before = live(&w).into_iter().fold(f64::INFINITY, f64::min);
    assert!(w.flip_2_3(0, 3));
    let after = live(&w);
    assert_eq!(after.len(), 3);
    assert!(
        after.iter().all(|&q| q > 2.0 * before),
        "{before} -> {after:?}"
    );
    // Undoing it is not an improvement.
    assert!(!w.remove_edge(2, 3, 4));
}

#[test]
fn three_tets_around_a_long_edge_become_two() {
    let mut points = bipyramid(0.8);
    let tags = TagTable::default();
    let mut w = work(
        &mut points,
        vec![[0, 1, 4, 3], [1, 2, 4, 3], [2, 0, 4, 3]],
        &tags,
    );
    assert!(live(&w).iter().all(|&q| q > 0.0), "positive tets");
    assert!(w.remove_edge(0, 3, 4));
    let after = live(&w);
    assert_eq!(after.len(), 2);
    assert!(after.iter().all(|&q| q > 69.0), "{after:?}");
    // A pair with good quality is not flipped back.
    let t = (0..w.tets.len()).find(|&t| w.alive[t]).unwrap() as u32;
    assert!((0..4).all(|k| !w.flip_2_3(t, k)));
}

#[test]
fn a_free_vertex_moves_towards_a_better_star_and_a_held_one_stays() {
    // Four tets around vertex 4, pushed close to the base of one of them.
    let mut points = vec![
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.02, 0.3, 0.3],
    ];
    let tets: Vec<[u32; 4]> = [[1, 2, 3, 4], [0, 3, 2, 4], [0, 1, 3, 4], [0, 2, 1, 4]]
        .into_iter()
        .map(|mut t| {
            let [a, b, c, d] = t.map(|v| points[v as usize]);
            if signed_volume(a, b, c, d) < 0.0 {
                t.swap(0, 1);
            }
            t
        })
        .collect();
    let tags = TagTable::new(&[1], &[FaceTag::Lateral]);
    let mut w = work(&mut points, tets, &tags);
    assert!(live(&w).iter().all(|&q| q > 0.0), "positive tets");
    let before = live(&w).into_iter().fold(f64::INFINITY, f64::min);
    // On an outer face with no sample surface to slide on, it is held.
    let lateral = tags.face_id(FaceTag::Lateral).unwrap();
    let f = face_opposite(w.tets[0], 0);
    w.faces.insert(face_key(f), (f, lateral));
    assert!(!w.smooth(4), "held vertices stay");
    w.faces.clear();
    assert!(w.smooth(4));
    let after = live(&w).into_iter().fold(f64::INFINITY, f64::min);
    assert!(after > before + 5.0, "{before} -> {after}");
}

#[test]
fn a_vertex_on_the_top_slides_within_it_and_stays_on_the_sample() {
    // A fan of six top faces around vertex 0, pushed towards vertex 1, over an
    // apex inside the sample; the tets of the fan are the star of vertex 0.
    let mut points = vec![[0.7, 0.0, 1.0]];
    for k in 0..6 {
        let a = k as f64 * std::f64::consts::PI / 3.0;
        points.push([a.cos(), a.sin(), 1.0]);
    }
    points.push([0.0, 0.0, 0.2]);
    let tets: Vec<[u32; 4]> = (0..6u32)
        .map(|k| {
            let mut t = [0, 1 + k, 1 + (k + 1) % 6, 7];
            let [a, b, c, d] = t.map(|v| points[v as usize]);
            if signed_volume(a, b, c, d) < 0.0 {
                t.swap(0, 1);
            }
            t
        })
        .collect();
    let tags = TagTable::new(&[1], &[FaceTag::Top]);
    let top = tags.face_id(FaceTag::Top).unwrap();
    let mut w = work(&mut points, tets, &tags);
    for k in 0..6u32 {
        let f = [0, 1 + k, 1 + (k + 1) % 6];
        w.faces.insert(face_key(f), (f, top));
    }
    w.sample = Some(SampleShape::Cylinder(crate::model::Cylinder {
        centre: [0.0, 0.0],
        radius: 10.0,
        z_min: 0.0,
        z_max: 1.0,
    }));
    let before = live(&w).into_iter().fold(f64::INFINITY, f64::min);
    assert!(w.smooth(0));
    let after = live(&w).into_iter().fold(f64::INFINITY, f64::min);
    let p = w.points[0];
    assert!(after > before + 1.0, "{before} -> {after}");
    assert_eq!(p[2], 1.0, "on the top");
    assert!(p[0] < 0.7, "towards the centre: {p:?}");
    assert!(norm(sub(p, [0.7, 0.0, 1.0])) <= w.slide_limit[0], "{p:?}");
    assert_eq!(w.surface_moves, 1);
    // Held, it stays.
    w.slide = false;
    w.points[0] = [0.7, 0.0, 1.0];
    assert!(!w.smooth(0));
}

const SLIVER: [u32; 4] = [0, 1, 2, 3];

/// Sliver 0 of height `h` over a unit triangle, and one tet on each of its faces
/// (their apexes far off: only topology matters for those).
fn sliver_with_neighbours(h: f64) -> (Vec<[f64; 3]>, Vec<[u32; 4]>) {
    let mut points = bipyramid(h);
    points.extend([
        [5.0, 5.0, 5.0],
        [6.0, 5.0, 5.0],
        [5.0, 6.0, 5.0],
        [5.0, 5.0, 6.0],
    ]);
    let mut tets = vec![SLIVER];
    for k in 0..4 {
        let [a, b, c] = face_opposite(SLIVER, k);
        tets.push([a, c, b, 5 + k as u32]);
    }
    (points, tets)
}

#[test]
fn a_sliver_between_two_faces_of_a_particle_joins_it_and_the_tags_follow() {
    // Sliver 0 in the matrix; across its faces opposite corners 0 and 1 lies
    // particle 2, across the other two more matrix.
    let sliver = SLIVER;
    let (mut points, tets) = sliver_with_neighbours(0.1);
    let tags = TagTable::new(&[1, 2], &[FaceTag::Interface(2)]);
    let interface = tags.face_id(FaceTag::Interface(2)).unwrap();
    let mut faces = FaceMap::new();
    for k in 0..2 {
        let f = face_opposite(sliver, k);
        faces.insert(face_key(f), (f, interface));
    }
    let mut w = work(&mut points, tets, &tags);
    w.region = vec![1, 2, 2, 1, 1];
    w.faces = faces;
    w.region_volume = vec![0.0, 100.0, 100.0];
    w.region_change = vec![0.0; 3];
    w.region_tets = vec![0, 3, 2];
    assert_eq!(w.reassign(0, 0.002), Some(false));
    assert_eq!(w.region[0], 2);
    // The faces towards the particle are inside it now; those towards the
    // matrix are its interface.
    let mut expected: Vec<[u32; 3]> = (2..4).map(|k| face_key(face_opposite(sliver, k))).collect();
    expected.sort_unstable();
    let mut got: Vec<[u32; 3]> = w.faces.keys().copied().collect();
    got.sort_unstable();
    assert_eq!(got, expected);
    assert!(w.faces.values().all(|&(_, id)| id == interface));
    // A tag the mesh does not have (a new contact) stops it.
    let tags = TagTable::new(&[1, 2, 3], &[FaceTag::Interface(2)]);
    let (mut points, tets) = sliver_with_neighbours(0.1);
    let mut w = work(&mut points, tets, &tags);
    w.region = vec![1, 2, 2, 3, 1];
    w.region_volume = vec![0.0, 100.0, 100.0, 100.0];
    w.region_change = vec![0.0; 4];
    w.region_tets = vec![0, 2, 2, 1];
    assert_eq!(w.reassign(0, 0.002), None);
    assert_eq!(w.region[0], 1);
}

/// A sliver between two faces of particle 2 that also has a tet on the sliver's
/// edge (0, 1) alone: giving it the sliver would make the particle touch itself
/// along that edge, so it stays in the matrix.
#[test]
fn a_sliver_is_not_given_to_a_particle_it_would_pinch() {
    let tags = TagTable::new(&[1, 2], &[FaceTag::Interface(2)]);
    let interface = tags.face_id(FaceTag::Interface(2)).unwrap();
    for on_the_edge in [false, true] {
        let (mut points, mut tets) = sliver_with_neighbours(0.1);
        let mut region = vec![1, 2, 2, 1, 1];
        if on_the_edge {
            let first = points.len() as u32;
            points.extend([[-5.0, -5.0, -5.0], [-6.0, -5.0, -5.0]]);
            tets.push([0, 1, first, first + 1]);
            region.push(2);
        }
        let mut w = work(&mut points, tets, &tags);
        for k in 0..2 {
            let f = face_opposite(SLIVER, k);
            w.faces.insert(face_key(f), (f, interface));
        }
        w.region_tets = vec![0, 3, region.len() - 3];
        w.region = region;
        w.region_volume = vec![0.0, 100.0, 100.0];
        w.region_change = vec![0.0; 3];
        let joined = w.reassign(0, 0.002).is_some();
        assert_eq!(
            joined, !on_the_edge,
            "with a tet on the edge: {on_the_edge}"
        );
    }
}

/// A sliver worth 1.5 budgets of the particle it would join: refused at 19
/// degrees, given to the particle below the 10 degree bound (twice the budget).
#[test]
fn a_sliver_below_the_bound_may_move_twice_the_volume_budget() {
    let tags = TagTable::new(&[1, 2], &[FaceTag::Interface(2)]);
    let interface = tags.face_id(FaceTag::Interface(2)).unwrap();
    for (h, joins) in [(0.1, false), (0.03, true)] {
        let (mut points, tets) = sliver_with_neighbours(h);
        let mut w = work(&mut points, tets, &tags);
        let quality = w.q(0);
        assert_eq!(quality < HARD_SLIVER_DEG, joins, "{h}: {quality}");
        let volume = w.tet_volume(0);
        w.region = vec![1, 2, 2, 1, 1];
        for k in 0..2 {
            let f = face_opposite(SLIVER, k);
            w.faces.insert(face_key(f), (f, interface));
        }
        w.region_volume = vec![0.0, 100.0, volume / (1.5 * 0.002)];
        w.region_change = vec![0.0; 3];
        w.region_tets = vec![0, 3, 2];
        assert_eq!(w.reassign(0, 0.002).is_some(), joins, "{h}: {quality}");
        assert_eq!(w.region[0], if joins { 2 } else { 1 });
    }
}

/// A sliver (0, 1, 2, 3) in region 2 whose crossing edges are (0, 1), low, and
/// (2, 3), `h` above: two tets of region 2 above close the ring around (2, 3),
/// two of region 3 below lie on its faces through (0, 1), which are tagged as
/// their contact.
fn sliver_on_a_contact(h: f64, tags: &TagTable) -> (Vec<[f64; 3]>, Vec<[u32; 4]>, FaceMap) {
    let points = vec![
        [-1.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, -1.0, h],
        [0.0, 1.0, h],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let positive = |t: [u32; 4]| {
        let [a, b, c, d] = t.map(|v| points[v as usize]);
        if signed_volume(a, b, c, d) > 0.0 {
            t
        } else {
            [t[1], t[0], t[2], t[3]]
        }
    };
    let tets: Vec<[u32; 4]> = [
        [0, 1, 2, 3],
        [2, 3, 1, 4],
        [2, 3, 4, 0],
        [0, 1, 2, 5],
        [0, 1, 3, 5],
    ]
    .map(positive)
    .to_vec();
    let contact = tags.face_id(FaceTag::Contact(2, 3)).unwrap();
    let faces = [[0, 1, 2], [0, 1, 3]]
        .map(|f| (face_key(f), (f, contact)))
        .into_iter()
        .collect();
    (points, tets, faces)
}

/// The work on [`sliver_on_a_contact`]: regions 2 (three tets) and 3 (two).
fn contact_work<'a>(
    points: &'a mut Vec<[f64; 3]>,
    tets: Vec<[u32; 4]>,
    faces: FaceMap,
    tags: &'a TagTable,
) -> Work<'a> {
    let mut w = work(points, tets, tags);
    w.region = vec![2, 2, 2, 3, 3];
    w.faces = faces;
    w.region_volume = vec![0.0, 0.0, 1.0, 1.0];
    w.region_change = vec![0.0; 4];
    w.region_tets = vec![0, 0, 3, 2];
    w
}

fn region_volumes(w: &Work<'_>) -> [f64; 2] {
    let mut v = [0.0; 2];
    for t in (0..w.tets.len()).filter(|&t| w.alive[t]) {
        v[w.region[t] as usize - 2] += w.tet_volume(t as u32);
    }
    v
}

#[test]
fn an_edge_split_lifts_a_sliver_on_a_contact_and_keeps_volumes_and_tags() {
    let tags = TagTable::new(&[1, 2, 3], &[FaceTag::Contact(2, 3)]);
    let (mut points, tets, faces) = sliver_on_a_contact(0.02, &tags);
    let mut w = contact_work(&mut points, tets, faces, &tags);
    let before = w.q(0);
    assert!(before < HARD_SLIVER_DEG, "{before}");
    let volumes = region_volumes(&w);
    let contact_faces = w.faces.clone();
    assert!(w.split_edge(2, 3));
    // The new vertex is inside region 2, off the sliver's plane; every tet is
    // better than the sliver was, and the contact is untouched.
    let worst = live(&w).into_iter().fold(f64::INFINITY, f64::min);
    assert!(worst > 2.0 * before, "{worst} from {before}");
    assert!(w.points[6][2] > 0.1, "{:?}", w.points[6]);
    assert_eq!(w.faces, contact_faces);
    for (got, want) in region_volumes(&w).iter().zip(volumes) {
        assert!((got - want).abs() < 1e-12, "{got} {want}");
    }
    assert_eq!(w.region_tets, vec![0, 0, 6, 2]);
}

#[test]
fn an_edge_split_that_does_not_help_is_undone() {
    // Splitting the contact edge (0, 1): its middle may only slide on the folded
    // contact, and the halves of the sliver are no better than it.
    let tags = TagTable::new(&[1, 2, 3], &[FaceTag::Contact(2, 3)]);
    let (mut points, tets, faces) = sliver_on_a_contact(0.02, &tags);
    let mut w = contact_work(&mut points, tets, faces, &tags);
    let (tets, faces, star) = (w.tets.clone(), w.faces.clone(), w.star.clone());
    assert!(!w.split_edge(0, 1));
    assert_eq!(w.points.len(), 6);
    assert_eq!(w.tets, tets);
    assert!(w.alive.iter().all(|&a| a));
    assert_eq!(w.faces, faces);
    assert_eq!(w.star, star);
    assert_eq!(w.region_tets, vec![0, 0, 3, 2]);
}
