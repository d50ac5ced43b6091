"""The ``env`` benchmark suite: steps per second of the mapped-floor environment.

See :mod:`sim.envs.bench` for what is measured; this module records the frontier agent's path,
runs the configurations and writes the BENCHMARKS.md section. ``floorbench bench --suite env``
starts ``python -m eval.bench_env --json OUT`` as a child process with one BLAS/OpenMP thread,
pinned to one core.
"""

from __future__ import annotations

import argparse
import json
import os

from sim.envs.bench import CONFIGS, cycle_path, replay, row_line
from sim.envs.mapped_floor import MappedFloorExploreEnv, MappedFloorNavEnv

__all__ = ["bench_env", "env_markdown", "record_frontier_path"]


def record_frontier_path(resolution, steps: int, *, scene: str = "office",
                         max_episode_steps: int = 150) -> list[tuple[int, int]]:
    """The frontier agent's ``(episode, action)`` pairs over fixed episodes 0, 1, ... .

    Each episode runs until the agent stops or ``max_episode_steps``; episodes are added until
    ``steps`` actions are recorded.
    """
    from eval.agents import FrontierAgent

    env = MappedFloorNavEnv(scene, resolution=resolution)
    agent = FrontierAgent(env)
    path: list[tuple[int, int]] = []
    n_episodes = len(env.fixed_episodes())
    episode = 0
    while len(path) < steps:
        obs, _ = env.reset(seed=episode, options={"episode": episode % n_episodes})
        agent.reset()
        for _ in range(min(max_episode_steps, steps - len(path))):
            action = agent.act(obs)
            path.append((episode, int(action)))
            obs, _, terminated, _, _ = env.step(action)
            if terminated:
                break
        episode += 1
    return path


def bench_env(resolutions=((80, 60), (160, 120), (320, 240), (640, 480)), steps: int = 300, *,
              scene: str = "office", configs=CONFIGS) -> dict:
    """Every row of the suite: per resolution the frontier path, then each configuration.

    The configurations of one resolution run one right after the other, so their ratios are
    measured under the same load. Above 160x120 only ``default`` runs (the others cost
    minutes there and show nothing new).
    """
    from sim.render_gl import gl_available

    gl_ok, gl_reason = gl_available()
    rows = []
    for width, height in resolutions:
        resolution = (int(width), int(height))
        path = record_frontier_path(resolution, steps, scene=scene)
        for config in (configs if width * height <= 160 * 120 else ("default",)):
            kwargs = {"resolution": resolution}
            this_path, cls = path, MappedFloorNavEnv
            if config == "iou":
                kwargs["iou_every_step"] = True
            elif config == "gl":
                if not gl_ok:
                    rows.append({"resolution": f"{width}x{height}", "config": config,
                                 "skipped": gl_reason})
                    continue
                kwargs["renderer"] = "gl"
            elif config == "v0-cycle":
                kwargs.update(mapped_floor_only=False, iou_every_step=True)
                this_path, cls = cycle_path(steps), MappedFloorExploreEnv
            elif config != "default":
                raise ValueError(f"config must be one of {CONFIGS}, got {config!r}")
            env = cls(scene, **kwargs)
            row = replay(env, this_path)
            if config != "gl":   # which ray caster gave the depth (sim.envs.robot.RobotSim.cast)
                row["depth_caster"] = ("primitive" if env.sim._primitive_caster is not None
                                       else "mj_multiRay")
            row.update(resolution=f"{width}x{height}", config=config,
                       path="fixed action cycle" if config == "v0-cycle" else "frontier agent")
            rows.append(row)
            print(row_line(row), flush=True)
    return {"suite": "env", "scene": scene, "steps": steps, "rows": rows,
            "goals_steps_per_s": {"80x60 default": 300, "160x120 default": 150,
                                  "160x120 iou": 100},
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "affinity": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
            else None}


def env_markdown(result: dict, info: dict) -> str:
    """The BENCHMARKS.md section of the suite."""
    goals = result["goals_steps_per_s"]
    lines = [
        "## Navigation environment: steps per second, one core",
        "",
        f"Command: `{info['command']}` (the suite runs in a child process with "
        "`OMP_NUM_THREADS=1` and the BLAS equivalents, pinned to one core with "
        "sched_setaffinity)  ",
        f"Date: {info['date']}  ",
        f"Machine: {info['machine']['nproc']} cores (nproc), {info['machine']['cpu_model']}, "
        f"Python {info['machine']['python']}; load average "
        f"{info['machine']['load_average_1_5_15']} when it started (on a shared machine "
        "compare the rows' ratios, measured one right after the other)",
        "",
        f"`MappedFloorNav-v1` in the {result['scene']}, mapping on, noise-free depth: the "
        f"frontier agent's actions over the first fixed episodes ({result['steps']} steps per "
        "row, recorded once per resolution, then replayed; only the environment is timed). "
        "`default`: the v1 defaults (no exact observed floor during steps); `iou`: "
        "`iou_every_step=True`; `gl`: `renderer=\"gl\"`; `v0-cycle`: the old benchmark "
        "(Explore, `mapped_floor_only=False`, a fixed action cycle), which jams the robot "
        "against a wall. Ray cast depth: " + _casters(result) + ".",
        "",
        "| resolution | config | steps / CPU s | steps / wall s | collisions | refused | "
        "frames with floor | valid pixels |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in result["rows"]:
        if "skipped" in row:
            lines.append(f"| {row['resolution']} | {row['config']} | skipped: "
                         f"{row['skipped']} | | | | | |")
            continue
        lines.append(
            f"| {row['resolution']} | {row['config']} | **{row['steps_per_cpu_s']:.0f}** | "
            f"{row['steps_per_wall_s']:.0f} | {row['collisions']} | {row['refused_moves']} | "
            f"{row['floor_frames']} / {row['frames']} | "
            f"{100 * row['valid_pixel_share']:.0f} % |")
    lines += ["", "Goals (steps per CPU second): " + "; ".join(
        f"{key} >= {value}{_verdict(result, key, value)}" for key, value in goals.items()) + "."]
    return "\n".join(lines)


def _casters(result: dict) -> str:
    names = sorted({row["depth_caster"] for row in result["rows"] if "depth_caster" in row})
    labels = {"primitive": "`sim.envs.raycast.PrimitiveRayCaster` (numpy, boxes, cylinders "
                           "and the floor)", "mj_multiRay": "`mujoco.mj_multiRay`"}
    return " and ".join(labels.get(name, name) for name in names) or "none"


def _verdict(result: dict, key: str, goal: float) -> str:
    resolution, config = key.split()
    for row in result["rows"]:
        if row.get("resolution") == resolution and row.get("config") == config \
                and "steps_per_cpu_s" in row:
            return " (met)" if row["steps_per_cpu_s"] >= goal else " (NOT met)"
    return " (not measured)"


def _resolutions(text: str):
    try:
        return [tuple(int(v) for v in item.lower().split("x")) for item in text.split(",")]
    except ValueError:
        raise ValueError(f"--resolutions must be WxH[,WxH...], got {text!r}") from None


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Steps per second of the mapped-floor "
                                     "environment on the frontier agent's path.")
    parser.add_argument("--resolutions", default="80x60,160x120,320x240,640x480",
                        help="comma-separated WxH (default 80x60,160x120,320x240,640x480; "
                             "above 160x120 only the default configuration)")
    parser.add_argument("--steps", type=int, default=300, help="steps per row (default 300)")
    parser.add_argument("--scene", default="office")
    parser.add_argument("--configs", default=",".join(CONFIGS),
                        help=f"comma-separated subset of {','.join(CONFIGS)}")
    parser.add_argument("--json", help="write the rows to this JSON file")
    args = parser.parse_args(argv)
    result = bench_env(_resolutions(args.resolutions), args.steps, scene=args.scene,
                       configs=tuple(args.configs.split(",")))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(result, handle, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
