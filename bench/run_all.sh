#!/usr/bin/env bash
# Regenerates every committed benchmark table and plot in bench/, and the trade table the package
# ships (taichi_snow/data/trade.json, read by --budget-ms); run on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
# The trade also writes bench/lee_slice.png (beside --plot). Its lee reference is the 1 m MacCormack grid
# (~0.5 s/step on 2 loaded cores), measured on the building scene only; --seconds 4 keeps the whole run short.
taichi-snow bench trade --seconds 4 --json taichi_snow/data/trade.json --plot bench/trade.png --md bench/trade.md
taichi-snow bench stability --json bench/stability.json --plot bench/stability.png
taichi-snow bench features --json bench/features.json --md bench/features.md
taichi-snow bench speed --json bench/speed.json --plot bench/speed.png --md bench/speed.md   # grid rows included
# (The grid rows alone, merged into an earlier full run: python -c "from taichi_snow.bench import speed;
#  speed.grid_only(json_path='bench/speed.json', md_path='bench/speed.md', base_json='bench/speed.json')";
#  the cover rows alone the same way: speed.cover_only(...))
# The GPU code paths on Mesa's CPU Vulkan driver (lavapipe); its times say nothing about a real GPU.
taichi-snow bench speed --quick --arch vulkan --json bench/speed_vulkan_lavapipe.json --md bench/speed_vulkan_lavapipe.md
