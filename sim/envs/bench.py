"""Steps per second of the mapped-floor environment on a realistic path (a benchmark, not a test).

This module replays paths and times the environment; :mod:`eval.bench_env` records the
frontier agent's path (``eval`` sits above ``sim``) and runs the suite.

The path: the frontier agent (:class:`eval.agents.FrontierAgent`) drives ``MappedFloorNav-v1``
through the first fixed office episodes at each resolution, and its actions are recorded. Each
configuration then replays those actions in a fresh environment (same episodes, same seeds)
while only the environment is timed (the agent's planning is not). Every row also says what the
robot did on the way, so a jammed robot cannot pass for a fast one: collisions, refused moves,
frames in which the fast mapper found a floor, and the share of valid depth pixels.

Configurations (all with mapping on, ``noise="none"``, the default ``mapped_floor_only=True``):

- ``default``: the v1 defaults (``iou_every_step=False``, ray cast depth);
- ``iou``: ``iou_every_step=True`` (the exact observed floor every step, as v0);
- ``gl``: ``renderer="gl"`` (OpenGL depth), when a context can be made;
- ``v0-cycle``: the old benchmark's loop for contrast: Explore, ``mapped_floor_only=False``,
  a fixed cycle of forward, forward, left, forward, left, left (it runs into a wall).

``python -m sim.envs.bench [--resolutions 80x60,160x120] [--steps 300] [--json OUT]`` prints
one line per row; ``floorbench bench --suite env`` runs it in a child process pinned to one core
with ``OMP_NUM_THREADS=1`` and writes BENCHMARKS.md. Rates are per CPU second of the process
(the one-core figure on a shared machine) and per wall second.
"""

from __future__ import annotations

import time

import numpy as np

from sim.envs.mapped_floor import FORWARD, TURN_LEFT

__all__ = ["ACTIONS", "CONFIGS", "cycle_path", "replay", "row_line"]

#: The old benchmark's action cycle (``v0-cycle``).
ACTIONS = [FORWARD, FORWARD, TURN_LEFT, FORWARD, TURN_LEFT, TURN_LEFT]
CONFIGS = ("default", "iou", "gl", "v0-cycle")


def replay(env, path, *, n_fixed: int | None = None) -> dict:
    """Replay ``(episode, action)`` pairs in ``env``, timing only the env's resets and steps.

    Returns
    -------
    dict
        ``steps``, ``cpu_s``, ``wall_s``, ``steps_per_cpu_s``, ``steps_per_wall_s`` (steps
        only, resets excluded), ``collisions``, ``refused_moves``, ``floor_frames`` (frames
        whose floor the fast mapper found, of ``frames``), ``valid_pixel_share`` (mean over
        the frames), ``episodes``.
    """
    base = env.unwrapped
    n_fixed = len(base.fixed_episodes()) if n_fixed is None else n_fixed
    cpu = wall = 0.0
    collisions = refused = no_floor = frames = 0
    valid = []
    current = None
    info: dict = {}
    episodes = 0

    def close_episode() -> None:
        nonlocal collisions, refused, no_floor, frames
        if current is not None:
            collisions += info["collisions"]
            refused += info["refused_moves"]
            no_floor += info["no_floor_frames"]
            frames += info["steps"] + 1

    for episode, action in path:
        if episode != current:
            close_episode()
            current = episode
            episodes += 1
            _, info = env.reset(seed=episode, options={"episode": episode % n_fixed})
            valid.append(float(np.count_nonzero(base._depth)) / base._depth.size)
        w0, c0 = time.perf_counter(), time.process_time()
        _, _, terminated, _, info = env.step(action)
        cpu += time.process_time() - c0
        wall += time.perf_counter() - w0
        valid.append(float(np.count_nonzero(base._depth)) / base._depth.size)
        if terminated:      # a replayed stop ends the episode; the next pair starts the next
            close_episode()
            current = None
    close_episode()
    steps = len(path)
    return {"steps": steps, "cpu_s": cpu, "wall_s": wall,
            "steps_per_cpu_s": steps / cpu if cpu > 0 else None,
            "steps_per_wall_s": steps / wall if wall > 0 else None,
            "collisions": int(collisions), "refused_moves": int(refused),
            "floor_frames": int(frames - no_floor), "frames": int(frames),
            "valid_pixel_share": float(np.mean(valid)), "episodes": episodes}


def cycle_path(steps: int) -> list[tuple[int, int]]:
    """The old benchmark's loop as ``(episode 0, action)`` pairs."""
    return [(0, ACTIONS[k % len(ACTIONS)]) for k in range(steps)]


def row_line(row: dict) -> str:
    if "skipped" in row:
        return f"{row['resolution']} {row['config']}: skipped ({row['skipped']})"
    return (f"{row['resolution']} {row['config']}: {row['steps_per_cpu_s']:.1f} steps per CPU "
            f"second ({row['steps_per_wall_s']:.1f} per wall second); {row['collisions']} "
            f"collisions, {row['refused_moves']} refused, floor in {row['floor_frames']}/"
            f"{row['frames']} frames, {100 * row['valid_pixel_share']:.0f} % valid pixels")




def main(argv=None) -> int:
    """``python -m sim.envs.bench``: the suite of :mod:`eval.bench_env` (same options)."""
    from eval.bench_env import main as bench_main

    return bench_main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
