#!/usr/bin/env bash
# The phantom sweep of docs/benchmarks.md: meshes fourteen phantoms with the CLI's
# defaults (one run each) and prints the table in Markdown.
#
#   cargo build --release && bash benches/phantom_sweep.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
tomomesh=target/release/tomomesh
[ -x "$tomomesh" ] || { echo "build first: cargo build --release" >&2; exit 2; }
out=${1:-$(mktemp -d)}
mkdir -p "$out"

# size seed, phantom flags, mesh flags, row label
cases=(
  "64 1||"
  "64 2|--xray|"
  "64 3||"
  "96 3||"
  "96 5||"
  "96 6|--xray|"
  "96 8|--container-wall 3|"
  "96 9|--xray --container-wall 3|"
  "96 3|--pores 40 --pore-diameter 5,9|--pores void"
  "96 5|--container-wall 3|--sieve-radius 1.5"
  "128 1||--downscale 2"
  "128 2|--xray|"
  "160 4||"
  "192 1|--xray|"
)

echo "| phantom (\`tomomesh phantom --size N --seed S\`, \`--xray\` for x-ray) | particles meshed | tets | dihedral | >= 20 deg | particle volume error median / worst | seconds |"
echo "|---|---|---|---|---|---|---|"
for case in "${cases[@]}"; do
  IFS='|' read -r size_seed phantom_flags mesh_flags <<<"$case"
  read -r size seed <<<"$size_seed"
  dir="$out/p${size}_${seed}_$(echo "$phantom_flags $mesh_flags" | tr -cd '[:alnum:]')"
  # shellcheck disable=SC2086
  "$tomomesh" phantom --size "$size" --seed "$seed" $phantom_flags --out "$dir" >/dev/null
  start=$(date +%s.%N)
  # shellcheck disable=SC2086
  "$tomomesh" mesh "$dir/scan.tif" -o "$dir/mesh.msh" $mesh_flags >"$dir/mesh.log" 2>&1 ||
    { echo "| $size^3 seed $seed $phantom_flags $mesh_flags | failed: $(tail -1 "$dir/mesh.log") |"; continue; }
  end=$(date +%s.%N)
  python3 - "$dir/mesh.json" "$size" "$seed" "$phantom_flags" "$mesh_flags" "$start" "$end" <<'EOF'
import json, sys
j = json.load(open(sys.argv[1]))
size, seed, pf, mf, start, end = sys.argv[2:8]
kind = "x-ray" if "--xray" in pf else "neutron"
flags = " ".join(f for f in pf.replace("--xray", "").split() if f)
label = f"{size}^3 {kind} seed {seed}"
if flags:
    label += f", `{flags}`"
if mf:
    label += f"; mesh `{mf}`"
q = j["quality"]
e = j["particle_volume_errors"]
dihedral = f"{q['min_dihedral_deg']:.2f}..{q['max_dihedral_deg']:.2f}"
if not q["bound_met"]:
    dihedral += ", **bound missed**"
tets = f"{j['tets']:,}".replace(",", " ")
print(f"| {label} | {j['particles_meshed']} | {tets} | {dihedral} | "
      f"{100 * q['share_min_dihedral_at_least_20']:.2f} % | "
      f"{100 * e['median']:.3f} % / {100 * e['worst']:.3f} % | {float(end) - float(start):.1f} |")
EOF
done
