//! Imaging-stage throughput and peak memory on phantoms, with Python peers where
//! installed (scipy, edt, cc3d, scikit-image). Prints a table; no timing assertions.
//!
//! `cargo bench --bench imaging -- [SIZE ...]` (default 256)

use std::io::Write;
use std::process::Command;
use std::time::Instant;

use tomomesh::imageops::{anisotropic_diffusion, diffusion_steps, fit_phases, median_filter, otsu};
use tomomesh::labelling::{distance_transform, watershed};
use tomomesh::model::{LabelVolume, Volume};
use tomomesh::phantom::{generate, PhantomOptions};
use tomomesh::pipeline::{Job, JobConfig};
use tomomesh::shared::components::{connected_components, Connectivity};
use tomomesh::shared::gaussian::gaussian_blur;
use tomomesh::shared::histogram::histogram;
use tomomesh::shared::measures::measure_labels;

/// A field of /proc/self/status in MB (Linux): VmHWM is the peak since the last reset.
fn status_mb(field: &str) -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1)?.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn reset_peak() {
    let _ = std::fs::write("/proc/self/clear_refs", "5");
}

struct Row {
    stage: &'static str,
    seconds: f64,
    /// Peak memory of the stage above what was resident before it (inputs excluded).
    extra_mb: f64,
}

fn time<T>(rows: &mut Vec<Row>, stage: &'static str, f: impl FnOnce() -> T) -> T {
    reset_peak();
    let before = status_mb("VmRSS:");
    let start = Instant::now();
    let out = f();
    let seconds = start.elapsed().as_secs_f64();
    rows.push(Row {
        stage,
        seconds,
        extra_mb: status_mb("VmHWM:") - before,
    });
    out
}

const PEERS: &str = r#"
import json, sys, time
import numpy as np
mask = np.load(sys.argv[1]); grey = np.load(sys.argv[2])
out = {}
def run(name, f):
    t = time.perf_counter(); f(); out[name] = time.perf_counter() - t
try:
    import scipy.ndimage as ndi
    run("scipy.ndimage EDT", lambda: ndi.distance_transform_edt(mask))
    run("scipy.ndimage label", lambda: ndi.label(mask))
    run("scipy.ndimage median r=1", lambda: ndi.median_filter(grey, footprint=ndi.generate_binary_structure(3, 2)))
    run("scipy.ndimage gaussian", lambda: ndi.gaussian_filter(grey, 1.0, truncate=3.0))
except ImportError:
    pass
try:
    import edt
    run("edt", lambda: edt.edt(mask, parallel=2))
except ImportError:
    pass
try:
    import cc3d
    run("cc3d", lambda: cc3d.connected_components(mask, connectivity=6))
except ImportError:
    pass
try:
    import scipy.ndimage as ndi
    from skimage.segmentation import watershed
    from skimage.morphology import h_maxima
    d = ndi.distance_transform_edt(mask)
    t = time.perf_counter()
    markers, _ = ndi.label(h_maxima(d, 0.5))
    watershed(-d, markers, mask=mask)
    out["skimage h_maxima + watershed"] = time.perf_counter() - t
except ImportError:
    pass
print(json.dumps(out))
"#;

fn peers(mask: &ndarray::Array3<bool>, grey: &ndarray::Array3<f32>) -> serde_json::Value {
    use ndarray_npy::WriteNpyExt;
    let dir = std::env::temp_dir().join(format!("tomomesh-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (m, g) = (dir.join("mask.npy"), dir.join("grey.npy"));
    mask.write_npy(std::fs::File::create(&m).unwrap()).unwrap();
    grey.write_npy(std::fs::File::create(&g).unwrap()).unwrap();
    let out = Command::new("python3")
        .args(["-c", PEERS])
        .arg(&m)
        .arg(&g)
        .output();
    let _ = std::fs::remove_dir_all(&dir);
    match out {
        Ok(o) if o.status.success() => serde_json::from_slice(&o.stdout).unwrap_or_default(),
        _ => serde_json::json!({}),
    }
}

fn bench(size: usize) {
    let mvox = (size * size * size) as f64 / 1e6;
    let mut rows = Vec::new();
    let p = time(&mut rows, "phantom", || {
        generate(&PhantomOptions {
            size,
            seed: 1,
            ..PhantomOptions::default()
        })
        .unwrap()
    });
    let grey = Volume::new(p.scan.grid, p.scan.data.mapv(f32::from));
    let blurred = time(&mut rows, "gaussian sigma=1", || {
        gaussian_blur(&grey.data, [1.0; 3])
    });
    time(&mut rows, "median r=1", || median_filter(&grey.data, 1));
    time(&mut rows, "histogram + otsu", || {
        otsu(&histogram(&blurred, None, 256))
    });
    // The denoising and separation of the default imaging stage, on their own.
    let zones = ndarray::Array3::from_elem(grey.data.dim(), tomomesh::model::zone::INNER);
    // Edge scale in scan units (about three noise deviations); the speed does not
    // depend on it.
    let edge = 3000.0;
    let diffused = time(&mut rows, "guided diffusion 1.5 vox", || {
        anisotropic_diffusion(
            grey.data.clone(),
            &blurred,
            &zones,
            edge,
            diffusion_steps(1.5),
        )
    });
    drop(zones);
    time(&mut rows, "histogram + mixture fit", || {
        fit_phases(
            &histogram(&diffused, None, 1024),
            0.05 * 50_000.0 + 1000.0,
            None,
        )
    });
    drop(diffused);
    // The true aggregate mask: a realistic input for the distance map and labelling.
    let mask = p.labels.data.mapv(|l| l >= 2);
    let dist = time(&mut rows, "EDT", || {
        distance_transform(&mask, grey.grid.spacing)
    });
    time(&mut rows, "connected components (6)", || {
        connected_components(&mask, Connectivity::Six)
    });
    let ws = time(&mut rows, "watershed", || {
        watershed(&dist, 0.5 * grey.grid.spacing[0] as f32, 0.0)
    });
    let mut ids = ws.ids.clone();
    ids.mapv_inplace(|l| if l > 0 { l + 1 } else { 1 });
    time(&mut rows, "measures", || {
        measure_labels(&LabelVolume::new(grey.grid, ids))
    });
    let mut config = JobConfig::default();
    config.labelling.sieve_radius_mm = Some(p.truth.sieve_radius_mm);
    let job = Job::new(config.clone()).unwrap();
    time(&mut rows, "whole imaging stage", || {
        job.segment(&grey).unwrap()
    });
    time(&mut rows, "whole labelling stage", || {
        job.label(&grey).unwrap()
    });
    // Pores as a phase: their mask in the imaging stage, their labels after the
    // particles'.
    let mut with_pores = config.clone();
    with_pores.labelling.pores = tomomesh::labelling::PoreMode::Region;
    let with_pores = Job::new(with_pores).unwrap();
    time(&mut rows, "whole labelling stage, pores apart", || {
        with_pores.label(&grey).unwrap()
    });
    config.imaging.median_radius_vox = 1;
    let with_median = Job::new(config).unwrap();
    time(&mut rows, "whole stage, median r=1", || {
        with_median.label(&grey).unwrap()
    });
    // The scan copied in and handed over (as the command line does): the memory
    // column is then the whole stage's, the scan included.
    time(&mut rows, "same, scan handed over", || {
        with_median.label_owned(grey.clone()).unwrap()
    });
    // A low-contrast x-ray scan of the same specimen: the raw scan's noise then
    // decides that boundaries are placed on the denoised image.
    let low = generate(&PhantomOptions {
        size,
        seed: 1,
        xray: true,
        aggregate_contrast: Some(0.1),
        noise: Some(0.02),
        noise_correlation_vox: 1.0,
        ..PhantomOptions::default()
    })
    .unwrap();
    let low_grey = Volume::new(low.scan.grid, low.scan.data.mapv(f32::from));
    drop(low);
    time(&mut rows, "imaging stage, low contrast", || {
        job.segment(&low_grey).unwrap()
    });
    drop(low_grey);
    let peer = peers(&mask, &grey.data);

    println!(
        "\n{size}^3 = {mvox:.1} Mvox, {} threads",
        rayon::current_num_threads()
    );
    println!(
        "{:<28} {:>9} {:>9} {:>10} {:>9}",
        "stage", "seconds", "Mvox/s", "extra MB", "B/voxel"
    );
    for r in &rows {
        let per_voxel = r.extra_mb * 1024.0 * 1024.0 / (mvox * 1e6);
        println!(
            "{:<28} {:>9.3} {:>9.1} {:>10.0} {:>9.1}",
            r.stage,
            r.seconds,
            mvox / r.seconds,
            r.extra_mb,
            per_voxel
        );
    }
    println!("(extra MB: peak resident memory of the stage above what was resident before it)");
    let ours = |stage: &str| rows.iter().find(|r| r.stage == stage).map(|r| r.seconds);
    let pairs = [
        ("EDT", "scipy.ndimage EDT"),
        ("EDT", "edt"),
        ("connected components (6)", "scipy.ndimage label"),
        ("connected components (6)", "cc3d"),
        ("median r=1", "scipy.ndimage median r=1"),
        ("gaussian sigma=1", "scipy.ndimage gaussian"),
        ("watershed", "skimage h_maxima + watershed"),
    ];
    println!(
        "{:<28} {:>30} {:>9} {:>14}",
        "stage", "peer", "peer s", "peer/tomomesh"
    );
    for (stage, name) in pairs {
        if let (Some(s), Some(ps)) = (ours(stage), peer.get(name).and_then(|v| v.as_f64())) {
            println!("{stage:<28} {name:>30} {ps:>9.3} {:>13.1}x", ps / s);
        }
    }
    let _ = std::io::stdout().flush();
}

fn main() {
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    for size in if sizes.is_empty() { vec![256] } else { sizes } {
        bench(size);
    }
}
