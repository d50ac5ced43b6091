"""``floorbench nav-eval``: a baseline agent over a scene's episodes in the mapped-floor envs."""

from __future__ import annotations

import time

from eval.commands.common import console, fmt, progress_bar
from eval.outputs import add_force_option


def evaluate(agent_name: str, *, scene: str = "office", episodes: int = 20, task: str = "nav",
             max_steps: int = 500, seed: int = 0, progress=None, **env_kwargs) -> dict:
    """Run ``agent_name`` for ``episodes`` episodes and summarise them.

    Episode ``i`` is fixed episode ``i`` of the scene (``sim/episodes/<scene-id>.json``) while
    the list lasts, then one sampled with ``reset(seed=seed + i)``.

    Parameters
    ----------
    agent_name : {"frontier", "random"}
    scene : str
    episodes : int, >= 1
    task : {"nav", "explore"}
        ``MappedFloorNav-v1`` or ``MappedFloorExplore-v1`` (their defaults; the episode's IoU
        from :meth:`MappedFloorEnv.episode_iou` at its end).
    max_steps : int, >= 1
        Steps before an episode is cut.
    seed : int
        Seeds the environment and the random agent.
    progress : callable(done, total), optional
    **env_kwargs
        Passed to the environment (``resolution``, ``noise``, ``mapped_floor_only``, ...).

    Returns
    -------
    dict
        ``{"agent", "scene", "task", "episodes": [per-episode dict], "summary": {...}}`` with
        per episode ``success``, ``spl`` (nav), ``coverage``, ``collisions``, ``refused_moves``,
        ``false_floor_m2``, ``iou``, ``steps``; the summary holds their means and
        ``steps_per_s``.
    """
    from eval.agents import make_agent
    from kinect_model.errors import SceneError
    from sim.envs.mapped_floor import MappedFloorExploreEnv, MappedFloorNavEnv

    if task not in ("nav", "explore"):
        raise ValueError(f"task must be 'nav' or 'explore', got {task!r}")
    if not (isinstance(episodes, int) and episodes >= 1):
        raise ValueError(f"episodes must be an integer >= 1, got {episodes!r}")
    if not (isinstance(max_steps, int) and max_steps >= 1):
        raise ValueError(f"max_steps must be an integer >= 1, got {max_steps!r}")
    cls = MappedFloorNavEnv if task == "nav" else MappedFloorExploreEnv
    env = cls(scene, **env_kwargs)
    agent = make_agent(agent_name, env, rng=seed)
    try:
        n_fixed = len(env.fixed_episodes())
    except SceneError:  # a scene without a fixed list: every episode is sampled
        n_fixed = 0
    rows = []
    started = time.perf_counter()
    total_steps = 0
    for i in range(episodes):
        if i < n_fixed:
            obs, info = env.reset(seed=seed + i, options={"episode": i})
        else:
            obs, info = env.reset(seed=seed + i)
        agent.reset()
        for step in range(max_steps):
            obs, _, terminated, _, info = env.step(agent.act(obs))
            if terminated:
                break
        total_steps += info["steps"]
        row = {"episode": i, "fixed": i < n_fixed, "success": bool(info["success"]),
               "coverage": float(info["coverage"]), "collisions": int(info["collisions"]),
               "refused_moves": int(info["refused_moves"]),
               "false_floor_m2": float(info["false_floor_m2"]), "iou": env.episode_iou(),
               "steps": int(info["steps"]), "path_length_m": float(info["path_length_m"])}
        if task == "nav":
            row["spl"] = float(info["spl"])
            row["episode_geodesic_m"] = float(info["episode_geodesic_m"])
        rows.append(row)
        if progress is not None:
            progress(i + 1, episodes)
    elapsed = time.perf_counter() - started
    keys = [k for k in ("success", "spl", "coverage", "collisions", "refused_moves",
                        "false_floor_m2", "iou", "steps") if k in rows[0]]
    summary = {k: sum(float(r[k]) for r in rows) / len(rows) for k in keys}
    summary["steps_per_s"] = total_steps / elapsed if elapsed > 0 else None
    return {"agent": agent_name, "scene": env.scene.name, "task": task, "max_steps": max_steps,
            "seed": seed, "episodes": rows, "summary": summary}


def run(args) -> int:
    from eval.atomic import write_json_atomic
    from eval.outputs import check_output_file, is_json_with

    if args.out:  # checked before the episodes run, so a refusal costs nothing
        check_output_file(args.out, force=args.force,
                          is_previous=is_json_with("agent", "episodes", "summary"))
    env_kwargs = {"mapped_floor_only": not args.anywhere, "noise": args.noise}
    if args.resolution:
        try:
            width, height = (int(v) for v in args.resolution.lower().split("x"))
        except ValueError:
            raise ValueError(f"--resolution must be WxH, got {args.resolution!r}") from None
        env_kwargs["resolution"] = (width, height)
    with progress_bar(f"{args.agent} on {args.scene}", args.episodes) as update:
        result = evaluate(args.agent, scene=args.scene, episodes=args.episodes, task=args.task,
                          max_steps=args.max_steps, seed=getattr(args, "seed", 0),
                          progress=update, **env_kwargs)
    s = result["summary"]
    parts = [f"agent {result['agent']}", f"scene {result['scene']}", f"task {args.task}",
             f"episodes {args.episodes}", f"success {fmt(s['success'])}"]
    if "spl" in s:
        parts.append(f"spl {fmt(s['spl'])}")
    parts += [f"coverage {fmt(s['coverage'])}", f"collisions {fmt(s['collisions'])}",
              f"refused {fmt(s['refused_moves'])}", f"false_floor_m2 {fmt(s['false_floor_m2'])}",
              f"steps {fmt(s['steps'])}", f"steps/s {fmt(s['steps_per_s'])}"]
    console.print("  ".join(parts), soft_wrap=True)
    if args.out:
        write_json_atomic(args.out, result)
        console.print(f"-> {args.out}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("nav-eval", help="run a baseline agent in the mapped-floor environments",
                       description="Run the random or frontier agent over a scene's fixed "
                                   "episodes in floorbench/MappedFloorNav-v1 (or Explore-v1) "
                                   "and print success, SPL, coverage and collisions (means over "
                                   "the episodes).")
    p.add_argument("--agent", choices=["frontier", "random"], default="frontier")
    p.add_argument("--scene", default="office", help="built-in scene (default office)")
    p.add_argument("--episodes", type=int, default=20, help="episodes to run (default 20)")
    p.add_argument("--task", choices=["nav", "explore"], default="nav",
                   help="PointNav (default) or exploration")
    p.add_argument("--max-steps", type=int, default=500, help="steps per episode (default 500)")
    p.add_argument("--resolution", help="depth resolution WxH (default 160x120)")
    p.add_argument("--noise", default="none", help="depth noise model (default none)")
    p.add_argument("--anywhere", action="store_true",
                   help="let the robot move off its mapped floor (mapped_floor_only=False)")
    p.add_argument("--out", help="write the per-episode results to this JSON file (an existing "
                                 "file is replaced only if it is an earlier nav-eval output)")
    add_force_option(p)
    p.set_defaults(func=run)
