"""``floorbench train-rl``: PPO (stable-baselines3) on ``MappedFloorNav-v1``, with a curve.

Needs the optional extra ``rl`` (``pip install '.[rl]'``: stable-baselines3 and a CPU torch).

The policy (``--policy small``, the default) is :class:`eval.ppo_nav.SmallNavCNN` in
stable-baselines3's ``MultiInputPolicy``: small conv stacks on the egocentric ``map`` (and, with
``--depth``, on the uint8 ``depth``), the point goal as ``(d, cos a, sin a)``, ``last_move``
and the last action (:class:`eval.ppo_nav.NavObservation`); ``--policy nature`` is sb3's
NatureCNN on each image. It trains on episodes sampled from seeds (``episodes="sampled"``) with
a curriculum on the start-goal geodesic distance (0-2 m growing to the fixed episodes' 1-6 m over
the first 40 % of the steps) and a shorter time limit (``--train-max-steps``), in ``--envs``
environments, and every ``--eval-every`` steps runs the deterministic policy on the scene's
fixed episodes (``sim/episodes/<scene-id>.json``, 20 for the office) with the env's default
reward and termination, the episodes ``floorbench nav-eval`` reports for the frontier and random
agents. Written to ``--out``:

- ``curve.json``: per evaluation the steps trained, wall and CPU seconds so far, success, SPL,
  mean steps, collisions and refused moves; per finished training episode its end step,
  return, length and success;
- ``curve.csv``: one row per evaluation (:data:`CSV_COLUMNS`), and ``summary.json``: the
  settings and those rows (the small files ``eval/baselines/ppo_office/`` keeps);
- ``curve.png``: success and SPL on the fixed episodes and the training episodes' success
  (a moving mean), and below the episodes' lengths, against environment steps;
- ``model.zip``: the final policy (``stable_baselines3.PPO.load``).
"""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

from eval.commands.common import console

#: PPO settings of the example (stable-baselines3 names), those of the run kept in
#: ``eval/baselines/ppo_office/``.
PPO_SETTINGS = {"n_steps": 128, "batch_size": 256, "n_epochs": 4, "learning_rate": 3e-4,
                "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.01, "clip_range": 0.2}
#: Training-only settings of the example (the evaluation is always the env's defaults).
TRAIN_DEFAULTS = {"policy": "small", "depth": False, "curriculum": True, "train_max_steps": 200,
                  "vec": "dummy"}
#: Share of ``--steps`` the curriculum takes to reach the fixed episodes' range.
CURRICULUM_SHARE = 0.4
#: Reward weights a training env may change (constructor kwargs of ``MappedFloorNavEnv``).
REWARD_KWARGS = ("success_bonus", "slack", "failed_stop_penalty", "collision_penalty",
                 "refused_penalty")


def _require_rl():
    try:
        import stable_baselines3
        import torch
    except ImportError as exc:
        raise ValueError(f"train-rl needs the optional extra 'rl' (pip install '.[rl]'): "
                         f"{exc}") from None
    return stable_baselines3, torch


def evaluate_policy_on_fixed(model, env, *, max_steps: int = 500) -> dict:
    """Run ``model`` (deterministic) on every fixed episode of ``env``'s scene.

    Parameters
    ----------
    model : stable_baselines3 algorithm, or anything with ``predict(obs, deterministic)``
    env : MappedFloorNavEnv, possibly wrapped (:class:`eval.ppo_nav.NavObservation`)
        Episode ``i`` is ``reset(seed=i, options={"episode": i})``; the env's own reward and
        termination.
    max_steps : int
        Steps before an episode is cut (as the 500-step time limit).

    Returns
    -------
    dict
        Means of ``success``, ``spl``, ``steps``, ``collisions``, ``refused_moves`` over the
        episodes, and ``episodes``.
    """
    n = len(env.unwrapped.fixed_episodes())
    rows = []
    for i in range(n):
        obs, info = env.reset(seed=i, options={"episode": i})
        for _ in range(max_steps):
            action, _ = model.predict(obs, deterministic=True)
            obs, _, terminated, _, info = env.step(int(action))
            if terminated:
                break
        rows.append((float(info["success"]), float(info["spl"]), info["steps"],
                     info["collisions"], info["refused_moves"]))
    keys = ("success", "spl", "steps", "collisions", "refused_moves")
    out = {k: sum(r[j] for r in rows) / n for j, k in enumerate(keys)}
    out["episodes"] = n
    return out


def _process_tree_cpu_s() -> float:
    """CPU seconds of this process and its live children (the SubprocVecEnv workers)."""
    import psutil

    me = psutil.Process()
    total = sum(me.cpu_times()[:2])
    for child in me.children(recursive=True):
        try:
            total += sum(child.cpu_times()[:2])
        except psutil.Error:
            pass
    return total


def _stop_on_request(flag: list):
    """A callback that ends ``learn`` once ``flag`` is non-empty (set by SIGUSR1)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class StopOnRequest(BaseCallback):
        def _on_step(self) -> bool:
            return not flag

    return StopOnRequest()


def train(*, steps: int, out: str | Path, scene: str = "office", envs: int = 8,
          resolution=(80, 60), eval_every: int = 50_000, eval_max_steps: int = 500,
          seed: int = 0, progress=None, policy: str = TRAIN_DEFAULTS["policy"],
          depth: bool = TRAIN_DEFAULTS["depth"],
          curriculum: bool = TRAIN_DEFAULTS["curriculum"], curriculum_steps: int | None = None,
          train_max_steps: int = TRAIN_DEFAULTS["train_max_steps"],
          vec: str = TRAIN_DEFAULTS["vec"], ppo: dict | None = None,
          reward: dict | None = None, eval_at_start: bool = True) -> dict:
    """Train PPO for ``steps`` environment steps; evaluate on the fixed episodes as it goes.

    Parameters
    ----------
    steps : int, >= 1
        Environment steps (summed over the ``envs`` environments).
    out : path
        Folder for ``curve.json``, ``curve.csv``, ``curve.png`` and ``model.zip``.
    scene : str
    envs : int, >= 1
    resolution : (width, height)
        Depth resolution (uint8 depth, ``depth_dtype="uint8"``).
    eval_every : int, >= 1
        Steps between evaluations (one more at the start and one at the end).
    eval_max_steps : int
    seed : int
        Seeds PPO, the training environments (``seed + k``) and hence the training episodes.
    progress : callable(done, total), optional
        Called every step; without it a log line every 10,000 steps (training episodes'
        success, length, the curriculum's range).
    policy : {"small", "nature"}
        :class:`eval.ppo_nav.SmallNavCNN`, or stable-baselines3's NatureCNN on each image
        (``MultiInputPolicy``'s default extractor, ``normalize_images=False``).
    depth : bool
        Give the policy the depth image (else the map, goal, last move and action only).
    curriculum : bool
        Training episodes' geodesic range from 0-2 m to the fixed episodes' 1-6 m over the
        first ``curriculum_steps`` steps (:func:`eval.ppo_nav.curriculum_range`); else 1-6 m.
    curriculum_steps : int, optional
        Length of the curriculum's ramp (default :data:`CURRICULUM_SHARE` of ``steps``), so a
        shorter run can follow a longer run's schedule.
    train_max_steps : int
        Time limit of a training episode (the evaluation's is ``eval_max_steps``).
    vec : {"dummy", "subproc"}
        Step the training envs in this process, or one process each.
    ppo : dict, optional
        Overrides of :data:`PPO_SETTINGS`.
    reward : dict, optional
        Reward weights of the training envs (:data:`REWARD_KWARGS`); the evaluation env keeps
        the defaults.
    eval_at_start : bool
        Evaluate the untrained policy too (up to 20 x ``eval_max_steps`` steps).

    Returns
    -------
    dict
        What ``curve.json`` holds.
    """
    sb3, torch = _require_rl()
    from gymnasium.wrappers import TimeLimit
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from eval.ppo_nav import NavObservation, SmallNavCNN, curriculum_range
    from sim.envs.mapped_floor import MappedFloorNavEnv

    for name, value in (("steps", steps), ("envs", envs), ("eval_every", eval_every),
                        ("eval_max_steps", eval_max_steps),
                        ("train_max_steps", train_max_steps)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if policy not in ("small", "nature"):
        raise ValueError(f"policy must be 'small' or 'nature', got {policy!r}")
    if vec not in ("dummy", "subproc"):
        raise ValueError(f"vec must be 'dummy' or 'subproc', got {vec!r}")
    settings = dict(PPO_SETTINGS)
    for key, value in (ppo or {}).items():
        if key not in PPO_SETTINGS:
            raise ValueError(f"unknown PPO setting {key!r} (one of {sorted(PPO_SETTINGS)})")
        settings[key] = value
    reward = dict(reward or {})
    for key in reward:
        if key not in REWARD_KWARGS:
            raise ValueError(f"unknown reward weight {key!r} (one of {list(REWARD_KWARGS)})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    env_kwargs = {"resolution": tuple(resolution), "depth_dtype": "uint8"}
    ramp_steps = (round(CURRICULUM_SHARE * steps) if curriculum_steps is None
                  else int(curriculum_steps))
    if ramp_steps < 0:
        raise ValueError(f"curriculum_steps must be >= 0, got {curriculum_steps!r}")
    first_range = curriculum_range(0, ramp_steps) if curriculum else (1.0, 6.0)

    def make(k: int):
        def thunk():
            import torch as torch_

            torch_.set_num_threads(1)
            env = MappedFloorNavEnv(scene, geodesic_range_m=first_range, **env_kwargs,
                                    **reward)
            env = NavObservation(TimeLimit(env, max_episode_steps=train_max_steps),
                                 depth=depth)
            env.reset(seed=seed + k)
            return Monitor(env, info_keywords=("success",))
        return thunk

    thunks = [make(k) for k in range(envs)]
    vec_env = DummyVecEnv(thunks) if vec == "dummy" else SubprocVecEnv(thunks)
    vec_env.seed(seed)
    eval_env = NavObservation(MappedFloorNavEnv(scene, **env_kwargs), depth=depth)
    policy_kwargs = {"normalize_images": False}
    if policy == "small":
        policy_kwargs.update(features_extractor_class=SmallNavCNN,
                             net_arch={"pi": [128], "vf": [128]})
    model = PPO("MultiInputPolicy", vec_env, seed=seed, verbose=0, device="cpu",
                policy_kwargs=policy_kwargs, **settings)
    # Our own curve.json is the training log: without a logger of its own, learn() would make an
    # empty tempdir/SB3-<date> folder on every run (stable_baselines3's configure()).
    model.set_logger(Logger(folder=None, output_formats=[]))
    wall0, cpu0 = time.perf_counter(), _process_tree_cpu_s()
    description = ("SmallNavCNN (eval/ppo_nav.py)" if policy == "small" else
                   "MultiInputPolicy's NatureCNN on each image, normalize_images=False")
    curve = {"scene": eval_env.unwrapped.scene.name, "resolution": list(resolution),
             "envs": envs, "seed": seed, "steps": steps, "ppo": settings,
             "policy": description,
             "train": {"policy": policy, "depth": depth, "curriculum": curriculum,
                       "curriculum_steps": ramp_steps if curriculum else 0,
                       "train_max_steps": train_max_steps, "vec": vec, "reward": reward},
             "parameters": int(sum(p.numel() for p in model.policy.parameters())),
             "versions": {"stable_baselines3": sb3.__version__, "torch": torch.__version__},
             "evaluations": [], "training_episodes": []}

    def evaluate(done: int) -> None:
        before = _process_tree_cpu_s()
        row = evaluate_policy_on_fixed(model, eval_env, max_steps=eval_max_steps)
        after = _process_tree_cpu_s()
        row.update(env_steps=done, wall_s=time.perf_counter() - wall0, cpu_s=after - cpu0,
                   eval_cpu_s=after - before)
        curve["evaluations"].append(row)
        console.print(f"steps {done}: success {row['success']:.2f} spl {row['spl']:.3f} "
                      f"mean steps {row['steps']:.0f} ({row['wall_s']:.0f} s)")
        _write(out, curve)
        model.save(out / "model.zip")

    log_every = 10_000

    class Curve(BaseCallback):
        def __init__(self):
            super().__init__()
            self._next = eval_every
            self._range = first_range
            self._next_log, self._logged = log_every, 0

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                episode = info.get("episode")
                if episode is not None:
                    curve["training_episodes"].append(
                        {"env_steps": int(self.num_timesteps), "return": float(episode["r"]),
                         "length": int(episode["l"]), "success": bool(info.get("success"))})
            if curriculum:
                now = curriculum_range(self.num_timesteps, ramp_steps)
                if now != self._range:
                    self._range = now
                    self.training_env.env_method("set_geodesic_range", *now)
            if self.num_timesteps >= self._next:
                self._next += eval_every
                evaluate(int(self.num_timesteps))
            if progress is not None:
                progress(min(self.num_timesteps, steps), steps)
            return True

        def _on_rollout_end(self) -> None:
            # a log line every log_every steps: the training episodes since the last one
            if self.num_timesteps < self._next_log:
                return
            self._next_log += log_every
            recent = curve["training_episodes"][self._logged:]
            self._logged = len(curve["training_episodes"])
            if recent and progress is None:
                wall = time.perf_counter() - wall0
                console.print(
                    f"steps {self.num_timesteps} ({wall:.0f} s, {self.num_timesteps / wall:.0f}"
                    f" steps/s): {len(recent)} training episodes, success "
                    f"{sum(e['success'] for e in recent) / len(recent):.2f}, length "
                    f"{sum(e['length'] for e in recent) / len(recent):.1f}, range "
                    f"{self._range[0]:.2f}-{self._range[1]:.2f} m")

    # SIGUSR1 ends training early (at the next step) with the final evaluation and files
    stop_requested = []
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGUSR1, lambda *_: stop_requested.append(True))
    if eval_at_start:
        evaluate(0)
    try:
        model.learn(total_timesteps=steps, callback=[Curve(), _stop_on_request(stop_requested)])
        if not curve["evaluations"] \
                or curve["evaluations"][-1]["env_steps"] != model.num_timesteps:
            evaluate(int(model.num_timesteps))
    finally:
        vec_env.close()
        if previous is not None:
            signal.signal(signal.SIGUSR1, previous)
    curve["stopped_early"] = bool(stop_requested)
    curve["wall_s"] = time.perf_counter() - wall0
    curve["cpu_s"] = _process_tree_cpu_s() - cpu0
    model.save(out / "model.zip")
    _write(out, curve)
    return curve


#: Columns of ``curve.csv`` (one row per evaluation on the fixed episodes).
CSV_COLUMNS = ("env_steps", "wall_s", "cpu_s", "eval_cpu_s", "success", "spl", "steps",
               "collisions", "refused_moves", "train_episodes", "train_success")


def curve_rows(curve: dict) -> list[dict]:
    """``curve.csv``'s rows: each evaluation, with the training episodes finished since the last.

    ``cpu_s`` is the CPU time of the whole run so far (this process and its workers),
    ``eval_cpu_s`` the part of it this evaluation took.

    ``train_episodes`` counts the training episodes that ended after the previous evaluation
    and by this one, ``train_success`` is their success share (None when there were none).
    """
    rows, last = [], -1
    for e in curve["evaluations"]:
        window = [t for t in curve["training_episodes"] if last < t["env_steps"] <= e["env_steps"]]
        last = e["env_steps"]
        row = {k: e.get(k) for k in CSV_COLUMNS[:9]}
        row["train_episodes"] = len(window)
        row["train_success"] = (sum(t["success"] for t in window) / len(window)
                                if window else None)
        rows.append(row)
    return rows


def _write_csv(path: Path, curve: dict) -> None:
    import csv
    import io

    from eval.atomic import write_text_atomic

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in curve_rows(curve):
        writer.writerow({k: (f"{v:.4f}" if isinstance(v, float) else ("" if v is None else v))
                         for k, v in row.items()})
    write_text_atomic(path, buffer.getvalue())


def _write(out: Path, curve: dict) -> None:
    from eval.atomic import write_json_atomic

    write_json_atomic(out / "curve.json", curve)
    # the small files (what eval/baselines/ppo_office/ keeps): no per-episode list
    write_json_atomic(out / "summary.json",
                      {k: v for k, v in curve.items() if k != "training_episodes"}
                      | {"curve": curve_rows(curve)})
    _write_csv(out / "curve.csv", curve)
    plot_curve(curve, out / "curve.png")


def plot_curve(curve: dict, path: str | Path) -> None:
    """The learning-curve figure of a ``curve.json`` dict."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    evals = curve["evaluations"]
    fig, (ax, ax_len) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    x = [e["env_steps"] for e in evals]
    ax.plot(x, [e["success"] for e in evals], "o-", label="success, fixed episodes")
    ax.plot(x, [e["spl"] for e in evals], "s-", label="SPL, fixed episodes")
    train_eps = curve["training_episodes"]
    ax_len.plot(x, [e["steps"] for e in evals], "o-", label="fixed episodes (deterministic)")
    if len(train_eps) >= 2:
        window = max(1, min(100, len(train_eps) // 5))
        kernel = np.ones(window) / window
        at = [e["env_steps"] for e in train_eps][window - 1:]
        ax.plot(at, np.convolve([float(e["success"]) for e in train_eps], kernel, mode="valid"),
                "-", alpha=0.6, label=f"success, training episodes ({window}-episode mean)")
        ax_len.plot(at, np.convolve([float(e["length"]) for e in train_eps], kernel,
                                    mode="valid"), "-", alpha=0.6,
                    label=f"training episodes ({window}-episode mean)")
    ax.axhline(0.5, color="grey", lw=0.8, ls="--")
    ax.set_ylabel("share / SPL")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(f"PPO on {curve['scene']} ({curve['resolution'][0]}x{curve['resolution'][1]}, "
                 f"{curve['envs']} envs)")
    ax.legend(loc="upper left", fontsize=8)
    ax_len.set_xlabel("environment steps")
    ax_len.set_ylabel("episode length, steps")
    ax_len.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _reward_arg(text: str) -> tuple[str, float]:
    key, sep, value = text.partition("=")
    if not sep or key not in REWARD_KWARGS:
        raise ValueError(f"--reward must be NAME=VALUE with NAME one of {list(REWARD_KWARGS)}, "
                         f"got {text!r}")
    try:
        return key, float(value)
    except ValueError:
        raise ValueError(f"--reward {key}: {value!r} is not a number") from None


def run(args) -> int:
    from eval.commands.common import progress_bar

    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution must be WxH, got {args.resolution!r}") from None
    ppo = {"n_steps": args.n_steps, "batch_size": args.batch_size, "gamma": args.gamma,
           "ent_coef": args.ent_coef, "learning_rate": args.lr}
    reward = dict(_reward_arg(text) for text in args.reward)
    from eval.outputs import TRAIN_RL_FOLDER, check_output_dir

    # written in place at each evaluation: a folder of the user's files is refused up front
    check_output_dir(args.out, TRAIN_RL_FOLDER, force=args.force)
    _require_rl()
    quiet_bar = getattr(args, "no_progress", False)
    with progress_bar(f"PPO on {args.scene}", args.steps, enabled=not quiet_bar) as update:
        curve = train(steps=args.steps, out=args.out, scene=args.scene, envs=args.envs,
                      resolution=(width, height), eval_every=args.eval_every,
                      eval_max_steps=args.eval_max_steps, seed=getattr(args, "seed", 0),
                      progress=None if quiet_bar else update,
                      policy=args.policy, depth=args.depth,
                      curriculum=not args.no_curriculum,
                      curriculum_steps=args.curriculum_steps,
                      train_max_steps=args.train_max_steps, vec=args.vec, ppo=ppo,
                      reward=reward, eval_at_start=not args.no_initial_eval)
    last = curve["evaluations"][-1]
    console.print(f"trained {last['env_steps']} steps in {curve['wall_s']:.0f} s wall "
                  f"({curve['cpu_s']:.0f} s CPU): success {last['success']:.2f}, "
                  f"spl {last['spl']:.3f} on {last['episodes']} fixed episodes -> {args.out}")
    return 0


def add_parser(sub) -> None:
    import argparse

    p = sub.add_parser(
        "train-rl", help="train PPO (stable-baselines3) in MappedFloorNav-v1",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Train PPO on sampled office episodes of floorbench/MappedFloorNav-v1 and "
                    "evaluate the deterministic policy every --eval-every steps on the scene's "
                    "20 fixed episodes, with the env's default reward and termination (the "
                    "episodes nav-eval reports for the frontier and random agents). Needs the "
                    "optional extra 'rl' (pip install '.[rl]').",
        epilog="Writes to --out: curve.csv (per evaluation: env_steps, wall_s, cpu_s, success, "
               "spl, mean steps, collisions, refused moves, and the training episodes "
               "finished since the last evaluation), curve.json (the same with every "
               "training episode and the settings), curve.png and model.zip "
               "(stable_baselines3.PPO.load; the observation is eval.ppo_nav.NavObservation's)."
               "\n\nkill -USR1 PID ends the training early: the policy is evaluated and "
               "the files written as at the end.\n\n--seed (shared option) seeds PPO and the training episodes. "
               "The defaults reproduce eval/baselines/ppo_office/ with --steps set as "
               "there.")
    p.add_argument("--steps", type=int, default=100_000,
                   help="environment steps to train, summed over the envs (default 100000)")
    p.add_argument("--out", default="train_rl",
                   help="output folder (default train_rl); an earlier train-rl folder is "
                        "overwritten, any other non-empty folder refused without --force")
    p.add_argument("--scene", default="office", help="built-in scene (default office)")
    p.add_argument("--envs", type=int, default=8, help="training environments (default 8)")
    p.add_argument("--vec", choices=["dummy", "subproc"], default=TRAIN_DEFAULTS["vec"],
                   help="step the envs in this process (dummy, default) or one process each")
    p.add_argument("--resolution", default="80x60",
                   help="depth resolution WxH, uint8 depth (default 80x60)")
    p.add_argument("--eval-every", type=int, default=50_000,
                   help="steps between evaluations on the fixed episodes (default 50000)")
    p.add_argument("--eval-max-steps", type=int, default=500,
                   help="steps per evaluation episode (default 500, the env's time limit)")
    g = p.add_argument_group("policy and training episodes")
    g.add_argument("--policy", choices=["small", "nature"], default=TRAIN_DEFAULTS["policy"],
                   help="small: eval.ppo_nav.SmallNavCNN (default); nature: sb3's NatureCNN "
                        "on each image")
    g.add_argument("--depth", action="store_true",
                   help="give the policy the depth image too (default: the map, the goal, "
                        "the last move and the last action)")
    g.add_argument("--no-curriculum", action="store_true",
                   help="train on 1-6 m goals from the start (default: 0-2 m growing to 1-6 m "
                        "over --curriculum-steps)")
    g.add_argument("--curriculum-steps", type=int, default=None, metavar="N",
                   help="steps over which the goal range grows (default 40%% of --steps)")
    g.add_argument("--train-max-steps", type=int, default=TRAIN_DEFAULTS["train_max_steps"],
                   help="time limit of a training episode (default %(default)s)")
    g.add_argument("--reward", action="append", default=[], metavar="NAME=VALUE",
                   help="a training env's reward weight (repeatable; one of "
                        f"{', '.join(REWARD_KWARGS)}); the evaluation keeps the defaults")
    g = p.add_argument_group("PPO (stable-baselines3 names)")
    g.add_argument("--n-steps", type=int, default=PPO_SETTINGS["n_steps"],
                   help="rollout length per env (default %(default)s)")
    g.add_argument("--batch-size", type=int, default=PPO_SETTINGS["batch_size"],
                   help="minibatch (default %(default)s)")
    g.add_argument("--gamma", type=float, default=PPO_SETTINGS["gamma"],
                   help="discount (default %(default)s)")
    g.add_argument("--ent-coef", type=float, default=PPO_SETTINGS["ent_coef"],
                   help="entropy coefficient (default %(default)s)")
    g.add_argument("--lr", type=float, default=PPO_SETTINGS["learning_rate"],
                   help="learning rate (default %(default)s)")
    p.add_argument("--no-initial-eval", action="store_true",
                   help="skip the evaluation of the untrained policy")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from eval.outputs import add_force_option

    add_force_option(p)
    p.set_defaults(func=run)
