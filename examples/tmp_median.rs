fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let mut state = 1u64;
    let a = ndarray::Array3::from_shape_fn((n, n, n), |_| {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32
    });
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let m = tomomesh::imageops::median_filter(&a, 1);
        println!(
            "{n}^3 median r=1 {:.3} s ({})",
            t.elapsed().as_secs_f64(),
            m[[1, 1, 1]]
        );
    }
}
