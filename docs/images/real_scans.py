"""Regenerates docs/images/real_scans.png: the mid-slices of the real neutron and
x-ray fixtures and the particles `tomomesh label` finds in them, with the fitted
sample outline.

    cargo build --release && python3 docs/images/real_scans.py

Needs tifffile, numpy and matplotlib (pip), and the fixtures (bash .ci/fetch-fixtures).
"""

import json
import pathlib
import subprocess
import sys
import tempfile

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import tifffile  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = pathlib.Path.home() / ".cache/tomomesh/fixtures"
TOMOMESH = ROOT / "target/release/tomomesh"
SLICE = 50


def labelled(scan: pathlib.Path, out: pathlib.Path):
    """The labels and the fitted cylinder of one scan, as the guide's table has them."""
    labels = out / (scan.stem + "_labels.tif")
    subprocess.run(
        [TOMOMESH, "label", scan, "-o", labels, "--voxel-size", "1", "--sieve-radius", "2.5"],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    report = json.loads(labels.with_suffix(".json").read_text())
    cylinder = find(report, "centre")
    return tifffile.imread(labels), cylinder


def find(tree, key):
    """The first mapping in a JSON tree that holds `key`."""
    if isinstance(tree, dict):
        if key in tree:
            return tree
        tree = list(tree.values())
    if isinstance(tree, list):
        for item in tree:
            found = find(item, key)
            if found is not None:
                return found
    return None


def main() -> int:
    names = {"neutron": "concrete_neutron-bin16.tif", "x-ray": "concrete_x-ray-bin16.tif"}
    figure, axes = plt.subplots(2, 2, figsize=(6.4, 6.4), dpi=100)
    rng = np.random.default_rng(1)
    with tempfile.TemporaryDirectory() as work:
        for row, (name, file) in enumerate(names.items()):
            scan = FIXTURES / file
            if not scan.exists():
                print(f"{scan}: missing; run `bash .ci/fetch-fixtures`", file=sys.stderr)
                return 1
            grey = tifffile.imread(scan)[SLICE].astype(float)
            labels, cylinder = labelled(scan, pathlib.Path(work))
            particles = labels[SLICE]
            # The grey range of the sample itself: the air and the mould would wash
            # out the x-ray scan's low contrast.
            cx, cy = cylinder["centre"]
            r = cylinder["radius"]
            y, x = np.indices(grey.shape)
            inside = np.hypot(x - cx, y - cy) < r
            lo, hi = np.percentile(grey[inside], [5, 99.8])
            shown = np.clip((grey - lo) / (hi - lo), 0, 1)
            colours = rng.uniform(0.2, 1.0, size=(int(labels.max()) + 1, 3))
            overlay = np.dstack([shown] * 3)
            mask = particles >= 2
            overlay[mask] = 0.45 * overlay[mask] + 0.55 * colours[particles[mask]]
            axes[row, 0].imshow(shown, cmap="gray", interpolation="nearest")
            axes[row, 0].set_title(f"{name}, slice z = {SLICE}", fontsize=8)
            axes[row, 1].imshow(overlay, interpolation="nearest")
            axes[row, 1].set_title("particles (sieve radius 2.5 mm), sample outline", fontsize=7)
            t = np.linspace(0, 2 * np.pi, 400)
            # Voxel centres are at whole millimetres (1 mm voxels from the origin).
            axes[row, 1].plot(cx + r * np.cos(t), cy + r * np.sin(t), color="#c00000", lw=0.8)
            for ax in axes[row]:
                ax.set_axis_off()
    figure.tight_layout()
    out = ROOT / "docs/images/real_scans.png"
    figure.savefig(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
