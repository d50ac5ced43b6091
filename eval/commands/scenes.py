"""``floorbench scenes``: the built-in scenes."""

from __future__ import annotations

from eval.commands.common import console
from rich.table import Table

def run(args) -> int:
    from scenes.builtin import get_scene, list_scenes

    table = Table(title="Built-in scenes")
    for column in ("name", "frames", "obstacles", "description"):
        table.add_column(column)
    for name in list_scenes():
        scene = get_scene(name)
        table.add_row(scene.name, str(len(scene.trajectory().poses)), str(len(scene.obstacles)),
                      scene.description)
    console.print(table)
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("scenes", help="list the built-in scenes")
    p.set_defaults(func=run)
