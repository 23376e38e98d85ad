#!/bin/bash
# Regenerates docs/images/report.png: the top of the HTML report of the real neutron
# fixture, as headless Chromium shows it.
#
#     cargo build --release && bash docs/images/report.sh
#
# Needs the fixtures (bash .ci/fetch-fixtures) and Debian's chromium.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
"$root/target/release/tomomesh" mesh ~/.cache/tomomesh/fixtures/concrete_neutron-bin16.tif \
  -o "$work/mesh.msh" --voxel-size 1 --sieve-radius 2.5 -q > /dev/null
chromium --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1000,1100 \
  --screenshot="$root/docs/images/report.png" "file://$work/mesh.html" 2> /dev/null
echo "wrote $root/docs/images/report.png"
