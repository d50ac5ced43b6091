"""``floorbench train-rl``: PPO (stable-baselines3) on ``MappedFloorNav-v1``, with a curve.

Needs the optional extra ``rl`` (``pip install '.[rl]'``: stable-baselines3 and a CPU torch).

The policy is stable-baselines3's ``MultiInputPolicy``: a NatureCNN (Mnih et al. 2015) on each
image observation (``depth`` (1, H, W) metres and ``map`` (1, 64, 64) labels, both fed as they
are: ``normalize_images=False``), the vectors (``pose``, ``pointgoal``, ``last_move``)
flattened beside them. It trains on episodes sampled from seeds (the training episodes;
``episodes="sampled"``) in ``--envs`` environments stepped in this process, and every
``--eval-every`` steps runs the deterministic policy on the scene's fixed episodes
(``sim/episodes/<scene-id>.json``, 20 for the office), the ones ``floorbench nav-eval``
reports for the frontier and random agents. Written to ``--out``:

- ``curve.json``: per evaluation the steps trained, wall and CPU seconds so far, success, SPL,
  mean steps, collisions and refused moves; per finished training episode its end step,
  return, length and success;
- ``curve.png``: success and SPL on the fixed episodes and the training episodes' success
  (a moving mean), and below the episodes' lengths, against environment steps;
- ``model.zip``: the final policy (``stable_baselines3.PPO.load``).
"""

from __future__ import annotations

import time
from pathlib import Path

from eval.commands.common import console

#: PPO settings of the example (stable-baselines3 names).
PPO_SETTINGS = {"n_steps": 256, "batch_size": 256, "n_epochs": 4, "learning_rate": 2.5e-4,
                "gamma": 0.99, "gae_lambda": 0.95, "ent_coef": 0.01, "clip_range": 0.2}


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
    model : stable_baselines3 algorithm
    env : MappedFloorNavEnv
        Unwrapped; episode ``i`` is ``reset(seed=i, options={"episode": i})``.
    max_steps : int
        Steps before an episode is cut (as the 500-step time limit).

    Returns
    -------
    dict
        Means of ``success``, ``spl``, ``steps``, ``collisions``, ``refused_moves`` over the
        episodes, and ``episodes``.
    """
    n = len(env.fixed_episodes())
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


def train(*, steps: int, out: str | Path, scene: str = "office", envs: int = 4,
          resolution=(80, 60), eval_every: int = 20_000, eval_max_steps: int = 500,
          seed: int = 0, progress=None) -> dict:
    """Train PPO for ``steps`` environment steps; evaluate on the fixed episodes as it goes.

    Parameters
    ----------
    steps : int, >= 1
        Environment steps (summed over the ``envs`` environments).
    out : path
        Folder for ``curve.json``, ``curve.png`` and ``model.zip``.
    scene : str
    envs : int, >= 1
    resolution : (width, height)
    eval_every : int, >= 1
        Steps between evaluations (one more at the start and one at the end).
    eval_max_steps : int
    seed : int
        Seeds PPO, the training environments (``seed + k``) and hence the training episodes.
    progress : callable(done, total), optional

    Returns
    -------
    dict
        What ``curve.json`` holds.
    """
    sb3, torch = _require_rl()
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sim.envs import MAX_EPISODE_STEPS
    from sim.envs.mapped_floor import MappedFloorNavEnv

    for name, value in (("steps", steps), ("envs", envs), ("eval_every", eval_every),
                        ("eval_max_steps", eval_max_steps)):
        if not (isinstance(value, int) and value >= 1):
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    env_kwargs = {"resolution": tuple(resolution)}

    def make(k: int):
        def thunk():
            from gymnasium.wrappers import TimeLimit

            env = TimeLimit(MappedFloorNavEnv(scene, **env_kwargs),
                            max_episode_steps=MAX_EPISODE_STEPS)
            env.reset(seed=seed + k)
            return Monitor(env, info_keywords=("success",))
        return thunk

    vec = DummyVecEnv([make(k) for k in range(envs)])
    vec.seed(seed)
    eval_env = MappedFloorNavEnv(scene, **env_kwargs)
    model = PPO("MultiInputPolicy", vec, seed=seed, verbose=0, device="cpu",
                policy_kwargs={"normalize_images": False}, **PPO_SETTINGS)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    curve = {"scene": eval_env.scene.name, "resolution": list(resolution), "envs": envs,
             "seed": seed, "steps": steps, "ppo": PPO_SETTINGS, "policy": "MultiInputPolicy "
             "(NatureCNN on depth and map, normalize_images=False)",
             "versions": {"stable_baselines3": sb3.__version__, "torch": torch.__version__},
             "evaluations": [], "training_episodes": []}

    def evaluate(done: int) -> None:
        row = evaluate_policy_on_fixed(model, eval_env, max_steps=eval_max_steps)
        row.update(env_steps=done, wall_s=time.perf_counter() - wall0,
                   cpu_s=time.process_time() - cpu0)
        curve["evaluations"].append(row)
        console.print(f"steps {done}: success {row['success']:.2f} spl {row['spl']:.3f} "
                      f"mean steps {row['steps']:.0f} ({row['wall_s']:.0f} s)")
        _write(out, curve)
        model.save(out / "model.zip")

    class Curve(BaseCallback):
        def __init__(self):
            super().__init__()
            self._next = eval_every

        def _on_step(self) -> bool:
            for info in self.locals.get("infos", []):
                episode = info.get("episode")
                if episode is not None:
                    curve["training_episodes"].append(
                        {"env_steps": int(self.num_timesteps), "return": float(episode["r"]),
                         "length": int(episode["l"]), "success": bool(info.get("success"))})
            if self.num_timesteps >= self._next:
                self._next += eval_every
                evaluate(int(self.num_timesteps))
            if progress is not None:
                progress(min(self.num_timesteps, steps), steps)
            return True

    evaluate(0)
    model.learn(total_timesteps=steps, callback=Curve())
    if not curve["evaluations"] or curve["evaluations"][-1]["env_steps"] != model.num_timesteps:
        evaluate(int(model.num_timesteps))
    curve["wall_s"] = time.perf_counter() - wall0
    curve["cpu_s"] = time.process_time() - cpu0
    model.save(out / "model.zip")
    _write(out, curve)
    return curve


def _write(out: Path, curve: dict) -> None:
    from eval.atomic import write_json_atomic

    write_json_atomic(out / "curve.json", curve)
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


def run(args) -> int:
    try:
        width, height = (int(v) for v in args.resolution.lower().split("x"))
    except ValueError:
        raise ValueError(f"--resolution must be WxH, got {args.resolution!r}") from None
    curve = train(steps=args.steps, out=args.out, scene=args.scene, envs=args.envs,
                  resolution=(width, height), eval_every=args.eval_every,
                  eval_max_steps=args.eval_max_steps, seed=getattr(args, "seed", 0))
    last = curve["evaluations"][-1]
    console.print(f"trained {last['env_steps']} steps in {curve['wall_s']:.0f} s wall "
                  f"({curve['cpu_s']:.0f} s CPU): success {last['success']:.2f}, "
                  f"spl {last['spl']:.3f} on {last['episodes']} fixed episodes -> {args.out}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("train-rl", help="train PPO (stable-baselines3) in MappedFloorNav-v1",
                       description="Train PPO with a CNN policy on sampled episodes and "
                                   "evaluate it on the scene's fixed episodes (needs the "
                                   "optional extra 'rl').")
    p.add_argument("--steps", type=int, default=100_000,
                   help="environment steps to train (default 100000)")
    p.add_argument("--out", default="train_rl", help="output folder (default train_rl)")
    p.add_argument("--scene", default="office", help="built-in scene (default office)")
    p.add_argument("--envs", type=int, default=4, help="environments (default 4)")
    p.add_argument("--resolution", default="80x60", help="depth resolution WxH (default 80x60)")
    p.add_argument("--eval-every", type=int, default=20_000,
                   help="steps between evaluations (default 20000)")
    p.add_argument("--eval-max-steps", type=int, default=500,
                   help="steps per evaluation episode (default 500)")
    p.set_defaults(func=run)

