#!/usr/bin/env bash
# Regenerates every committed benchmark table and plot in bench/, and the trade table the package
# ships (taichi_snow/data/trade.json, read by --budget-ms); run on an otherwise idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
taichi-snow bench trade --json taichi_snow/data/trade.json --plot bench/trade.png --md bench/trade.md
taichi-snow bench stability --json bench/stability.json --plot bench/stability.png
taichi-snow bench features --json bench/features.json --md bench/features.md
taichi-snow bench speed --json bench/speed.json --plot bench/speed.png --md bench/speed.md
# The GPU code paths on Mesa's CPU Vulkan driver (lavapipe); its times say nothing about a real GPU.
taichi-snow bench speed --quick --arch vulkan --json bench/speed_vulkan_lavapipe.json --md bench/speed_vulkan_lavapipe.md
