"""``floorbench scenes``: list the built-in scenes and their trajectories; draw or export one.

    floorbench scenes                                   # the table (= floorbench scenes list)
    floorbench scenes show NAME --out scene.png         # the plan, trajectory, frusta, seen floor
    floorbench scenes show --scene-file room.json --out scene.png
    floorbench scenes export NAME --out scene.json      # the scene file (e.g. of procedural:7)

``NAME`` is a scene id or alias (``classroom-v1``, ``office``) or ``procedural:<seed>``.
"""

from __future__ import annotations

from rich.table import Table

from eval.commands.common import console
from eval.outputs import add_force_option
from kinect_model.errors import SceneError

ACTIONS = ("list", "show", "export")


def _scene(args):
    from scenes.builtin import get_scene
    from scenes.io import load_scene_file

    if args.scene_file:
        if args.name:
            raise SceneError(f"give a scene NAME or --scene-file, not both (got {args.name!r} "
                             f"and {args.scene_file!r})")
        return load_scene_file(args.scene_file)
    if not args.name:
        raise SceneError(f"'floorbench scenes {args.action}' needs a scene NAME (see "
                         f"'floorbench scenes') or --scene-file")
    return get_scene(args.name)


def _list() -> int:
    from scenes.builtin import get_scene, list_scenes

    table = Table(title="Built-in scenes")
    table.add_column("name", no_wrap=True)
    table.add_column("trajectory (frames)", no_wrap=True)
    table.add_column("obst.", justify="right")
    table.add_column("walls/doors", justify="right")
    table.add_column("description", ratio=1)
    for name in list_scenes():
        scene = get_scene(name)
        trajectories = "\n".join(f"{t.name} ({len(t.poses)})" for t in scene.trajectories)
        openings = sum(len(w.openings) for w in scene.walls)
        table.add_row(scene.name, trajectories, str(len(scene.obstacles)),
                      f"{len(scene.walls)}/{openings}", scene.description)
    console.print(table)
    console.print("Also procedural:<seed> (any integer seed >= 0): a generated floor plan, the "
                  "same for the same seed, e.g. 'floorbench scenes show procedural:7 --out "
                  "plan.png'.")
    return 0


def run(args) -> int:
    action = args.action or "list"
    if action == "list":
        if args.name or args.scene_file or args.out:
            raise SceneError("'floorbench scenes list' takes no NAME, --scene-file or --out")
        return _list()
    if not args.out:
        raise SceneError(f"'floorbench scenes {action}' needs --out "
                         f"({'a .png file' if action == 'show' else 'a .json file'})")
    from eval.outputs import check_output_file, is_json_with, is_png

    inputs = [args.scene_file] if args.scene_file else []
    check_output_file(args.out, inputs=inputs, force=args.force,
                      is_previous=is_png if action == "show" else is_json_with("name", "outline"))
    scene = _scene(args)
    if action == "show":
        from eval.scene_plot import save_scene_plot

        if args.trajectory is not None:
            try:
                scene.trajectory(args.trajectory)
            except ValueError as exc:
                raise SceneError(str(exc)) from exc
        save_scene_plot(scene, args.out, trajectory=args.trajectory)
        console.print(f"wrote {args.out} ({scene.name})")
        return 0
    from eval.atomic import write_json_atomic
    from scenes.io import scene_to_dict

    write_json_atomic(args.out, scene_to_dict(scene))
    console.print(f"wrote {args.out} ({scene.name})")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "scenes", help="list the built-in scenes; draw or export one",
        description="Without arguments: list the built-in scenes and their trajectories. "
                    "'show NAME --out plan.png' draws a scene's plan (walls, openings, "
                    "obstacles, the trajectory with the sensor's view footprints and the exact "
                    "observed floor); 'export NAME --out scene.json' writes its scene file. "
                    "NAME is an id or alias (see the list) or procedural:<seed>.")
    p.add_argument("action", nargs="?", choices=ACTIONS, default=None,
                   help="list (default), show or export")
    p.add_argument("name", nargs="?", default=None, metavar="NAME",
                   help="scene id or alias, or procedural:<seed>")
    p.add_argument("--scene-file", default=None, metavar="FILE",
                   help="a scene JSON file instead of NAME")
    p.add_argument("--trajectory", default=None, metavar="NAME",
                   help="the trajectory to draw (default: the scene's first)")
    p.add_argument("--out", default=None, metavar="PATH",
                   help="output file: the PNG of 'show', the JSON of 'export' (replaces only "
                        "an earlier one unless --force)")
    add_force_option(p)
    p.set_defaults(func=run)
