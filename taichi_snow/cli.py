"""The `taichi-snow` command line: check, simulate.

Scene errors print one line, PATH:LINE: key: reason, and exit with code 2.
"""
import argparse
import json
import sys

import numpy as np

from .scene import Scene, SceneError

ARCH_CHOICES = ["cpu", "gpu", "cuda", "vulkan", "metal"]


def _summary(scene) -> str:
    from . import lattice
    lay = lattice.build(scene)
    c = lay.counts()
    d = scene.domain
    feats = lattice.features(scene, lay)
    size = " x ".join(f"{s:g}" for s in d.size)
    return "\n".join([
        f"scene: {scene.name}  ({scene.source})",
        f"  {scene.description}" if scene.description else "  (no description)",
        f"domain: {size} m, cells {list(d.cells)}, spacing {d.spacing:g} m, sides {d.sides}, "
        f"fixed layers {list(d.fixed_layers) or 'none'}",
        f"time: dt {scene.time.dt:g} s x {scene.time.substeps} substeps, integrator {scene.time.integrator}",
        f"air particles: {sum(c.values())} (free {c['free']}, fixed {c['fixed']}, "
        f"building {c['building']}, mover {c['mover']})",
        f"snow particles: {scene.snow.count}",
        f"features: {', '.join(feats)}",
    ])


def cmd_check(args) -> int:
    scene = Scene.load(args.scene)
    print(_summary(scene))
    return 0


def cmd_simulate(args) -> int:
    scene = Scene.load(args.scene)
    from .simulation import Simulation
    sim = Simulation(scene, arch=args.arch, seed=args.seed)
    if args.steps > 1:
        sim.step(1)          # the first step compiles; time the rest apart
        sim.step(args.steps - 1)
    elif args.steps == 1:
        sim.step(1)
    stats = sim.stats()
    if args.out:
        np.savez(args.out, **sim.snapshot())
    if args.json:
        print(json.dumps(stats))
    else:
        v = stats["snow_mean_velocity"]
        print(f"{scene.name}: {stats['steps']} steps, {stats['sim_time_s']:.2f} s simulated on {stats['arch']}, "
              f"{stats['wall_ms_per_step']:.2f} ms/step")
        print(f"  snow mean velocity ({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f}) m/s, respawned "
              f"{stats['snow_respawned_ground']} at the ground, {stats['snow_respawned_collision']} by collision")
        print(f"  air max speed {stats['air_max_speed']:.3f} m/s, finite {stats['finite']}")
    return 0 if stats["finite"] else 3


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="taichi-snow", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    c = sub.add_parser("check", help="validate a scene and print a summary")
    c.add_argument("scene")
    c.set_defaults(func=cmd_check)
    s = sub.add_parser("simulate", help="run a scene headless")
    s.add_argument("scene")
    s.add_argument("--steps", type=int, default=240)
    s.add_argument("--arch", choices=ARCH_CHOICES, default="cpu")
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--json", action="store_true", help="print one JSON object of statistics")
    s.add_argument("--out", help="write the final state to this .npz file")
    s.set_defaults(func=cmd_simulate)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except SceneError as e:
        print(str(e), file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
