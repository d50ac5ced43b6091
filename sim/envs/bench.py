"""Steps per second of the mapped-floor environment (a benchmark, not a test).

``python -m sim.envs.bench [--resolution 160x120] [--steps 300] [--scene office]`` runs the
Explore environment with mapping on (render, noise-free depth, fast mapping, ground-truth
metrics every step) for a fixed cycle of actions and prints steps/s. Pin it to one core with
``taskset -c 0`` and ``OMP_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import time

from sim.envs.mapped_floor import FORWARD, TURN_LEFT, MappedFloorExploreEnv

ACTIONS = [FORWARD, FORWARD, TURN_LEFT, FORWARD, TURN_LEFT, TURN_LEFT]


def steps_per_second(resolution=(160, 120), steps: int = 300, scene: str = "office",
                     seed: int = 0) -> tuple[float, float]:
    """Steps per wall-clock second and per CPU second of this process over ``steps`` steps.

    On a shared machine the CPU rate is the one-core figure (the wall rate also counts the
    time other processes held the core).
    """
    env = MappedFloorExploreEnv(scene, resolution=resolution, mapped_floor_only=False)
    env.reset(seed=seed)
    wall, cpu = time.perf_counter(), time.process_time()
    for k in range(steps):
        env.step(ACTIONS[k % len(ACTIONS)])
    return steps / (time.perf_counter() - wall), steps / (time.process_time() - cpu)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", default="160x120")
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--scene", default="office")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.resolution.split("x"))
    wall, cpu = steps_per_second((width, height), args.steps, args.scene)
    print(f"{args.scene} {width}x{height}: {cpu:.1f} steps per CPU second, "
          f"{wall:.1f} steps per wall second")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
