#!/usr/bin/env bash
# Regenerates every committed benchmark table and plot in docs/results/, and the trade table the package
# ships (taichi_snow/data/trade.json, read by --budget-ms); run on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/../.."
# The trade also writes docs/results/lee_slice.png (beside --plot). Its lee reference is the 1 m MacCormack grid
# (~0.5 s/step on 2 loaded cores), measured on the building scene only; --seconds 4 keeps the whole run short.
taichi-snow bench trade --seconds 4 --json taichi_snow/data/trade.json --plot docs/results/trade.png --md docs/results/trade.md
taichi-snow bench stability --json docs/results/stability.json --plot docs/results/stability.png
taichi-snow bench features --json docs/results/features.json --md docs/results/features.md
taichi-snow bench speed --json docs/results/speed.json --plot docs/results/speed.png --md docs/results/speed.md   # grid rows included
# (The grid rows alone, merged into an earlier full run: python -c "from taichi_snow.bench import speed;
#  speed.grid_only(json_path='docs/results/speed.json', md_path='docs/results/speed.md', base_json='docs/results/speed.json')";
#  the cover rows alone the same way: speed.cover_only(...))
# The GPU code paths on Mesa's CPU Vulkan driver (lavapipe); its times say nothing about a real GPU.
taichi-snow bench speed --quick --arch vulkan --json docs/results/speed_vulkan_lavapipe.json --md docs/results/speed_vulkan_lavapipe.md
# The trade's cover column on the boundary-layer cover scenes (long: each 1 m reference is 5-12 min here).
taichi-snow bench trade --cover --json docs/results/trade_cover.json --md docs/results/trade_cover.md
# The grid air against published flows, through scenes (each tens of minutes).
python -m taichi_snow.bench.fetch
python -m taichi_snow.bench.layer_cube
python -m taichi_snow.bench.snowdrift_cube --seconds 30 --count 150000
