"""The report of a run: ``report.md`` and a self-contained ``report.html`` in the output folder.

A report is a list of :class:`Section` s, each a list of blocks (paragraphs, tables, figures);
:func:`write_report` renders it twice: Markdown with the figures as ``figures/<name>.png`` beside
it, and HTML with the same figures embedded as base64 PNG, so the one file can be mailed. The
``*_sections`` functions build the sections of each experiment the way the thesis reports it,
table by table, with the thesis's figure beside ours. No plotting here (:mod:`eval.figures`).
"""

from __future__ import annotations

import base64
import html
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from eval.atomic import write_bytes_atomic, write_text_atomic

__all__ = [
    "Figure",
    "Paragraph",
    "Section",
    "Table",
    "experiment_sections",
    "fmt",
    "mean_std",
    "render_html",
    "render_markdown",
    "rules_section",
    "seeds_section",
    "table8_sections",
    "table9_sections",
    "write_report",
]


@dataclass(frozen=True)
class Paragraph:
    """A paragraph; `code` and **bold** are kept in Markdown and rendered in HTML."""

    text: str


@dataclass(frozen=True)
class Table:
    """A table of text cells (``rows``: one list of ``len(headers)`` strings per row)."""

    headers: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    """A figure block: ``png`` None means it could not be drawn (``note`` says why)."""

    name: str
    caption: str
    png: bytes | None
    note: str = ""


@dataclass
class Section:
    """A ``##`` section: a title and its blocks (Paragraph, Table, Figure) in order."""

    title: str
    blocks: list = field(default_factory=list)


# ----------------------------------------------------------------------------- formatting


def fmt(value, digits: int = 3) -> str:
    """A number, list or None as report text."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.{digits}f}" if abs(value) < 100 else f"{value:.1f}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt(v, digits) for v in value) + "]"
    return str(value)


def mean_std(values: list, digits: int = 3) -> str:
    """``mean ± std`` (sample std) of numbers; just the number for one value; '-' for none."""
    values = [float(v) for v in values if v is not None]
    if not values:
        return "-"
    if len(values) == 1:
        return fmt(values[0], digits)
    mean = sum(values) / len(values)
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


# ----------------------------------------------------------------------------- rendering


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_markdown(title: str, sections: list[Section]) -> str:
    """The report as Markdown; figures referenced as ``figures/<name>.png``."""
    lines = [f"# {title}", ""]
    for section in sections:
        lines += [f"## {section.title}", ""]
        for block in section.blocks:
            if isinstance(block, Paragraph):
                lines += [block.text, ""]
            elif isinstance(block, Table):
                if block.caption:
                    lines += [f"*{block.caption}*", ""]
                lines.append("| " + " | ".join(_md_cell(h) for h in block.headers) + " |")
                lines.append("|" + "---|" * len(block.headers))
                lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |"
                          for row in block.rows]
                lines.append("")
            elif isinstance(block, Figure):
                if block.png is not None:
                    lines += [f"![{block.caption}](figures/{block.name}.png)", ""]
                lines += [f"*{block.caption}*" + (f" — {block.note}" if block.note else ""), ""]
    return "\n".join(lines).rstrip() + "\n"


_CSS = """body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222}table{border-collapse:collapse;margin:.5em 0 1.2em}td,th{border:1px solid #ccc;
padding:3px 8px;text-align:left;font-size:13px}th{background:#f0f0f0}figure{margin:1em 0}
img{max-width:100%}figcaption{font-size:13px;color:#444}.note{color:#a05000}code{background:
#f4f4f4;padding:0 3px}"""


def _inline_html(text: str) -> str:
    escaped = html.escape(text)
    escaped = re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", escaped)


def render_html(title: str, sections: list[Section]) -> str:
    """The report as one HTML page; figures embedded as base64 PNG."""
    parts = ["<!DOCTYPE html>", "<html lang='en'><head><meta charset='utf-8'>",
             f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>"]
    for section in sections:
        parts.append(f"<h2>{html.escape(section.title)}</h2>")
        for block in section.blocks:
            if isinstance(block, Paragraph):
                parts.append(f"<p>{_inline_html(block.text)}</p>")
            elif isinstance(block, Table):
                parts.append("<table>")
                if block.caption:
                    parts.append(f"<caption>{_inline_html(block.caption)}</caption>")
                parts.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>"
                                              for h in block.headers) + "</tr>")
                for row in block.rows:
                    parts.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>"
                                                  for c in row) + "</tr>")
                parts.append("</table>")
            elif isinstance(block, Figure):
                parts.append("<figure>")
                if block.png is not None:
                    data = base64.b64encode(block.png).decode("ascii")
                    parts.append(f"<img alt='{html.escape(block.name)}' "
                                 f"src='data:image/png;base64,{data}'>")
                parts.append(f"<figcaption>{_inline_html(block.caption)}")
                if block.note:
                    parts.append(f" <span class='note'>{_inline_html(block.note)}</span>")
                parts.append("</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(out_dir: str | Path, title: str, sections: list[Section]) -> tuple[Path, Path]:
    """Write ``report.md``, ``figures/*.png`` and ``report.html`` into ``out_dir``, atomically.

    Returns
    -------
    (Path, Path)
        ``report.md`` and ``report.html``.
    """
    out = Path(out_dir)
    for section in sections:
        for block in section.blocks:
            if isinstance(block, Figure) and block.png is not None:
                write_bytes_atomic(out / "figures" / f"{block.name}.png", block.png)
    md_path, html_path = out / "report.md", out / "report.html"
    write_text_atomic(md_path, render_markdown(title, sections))
    write_text_atomic(html_path, render_html(title, sections))
    return md_path, html_path


# ----------------------------------------------------------------------------- experiments


def _setup_paragraph(experiment, run, n_seeds: int) -> str:
    from kinect_model.noise import noise_label

    manifest, params = run.manifest, run.result.params
    sensor = manifest["sensor"]
    noise = manifest["noise"]
    return (f"Scene `{manifest['scene']['name']}`, {len(manifest['frames'])} frames at "
            f"{sensor.get('width', '?')}x{sensor.get('height', '?')}, depth noise "
            f"`{noise_label(noise)}`, {n_seeds} seed(s) from {run.seed}. Experiment settings: "
            f"{params.decimation.target_faces} faces, RANSAC "
            f"{100 * params.ransac.distance_threshold_m:g} cm / "
            f"{100 * params.ransac.min_consensus_fraction:g} %, normal threshold "
            f"{params.region_growing.normal_threshold:g}, {100 * params.raster.pixel_size_m:g} cm "
            f"pixels, `{params.raster.fill}` fill, contour back to metres by "
            f"`{params.contour.pixel_to_world}`, rotation from `{params.rotation_source}`"
            + (" (plane normals, as the thesis)" if params.rotation_source == "planes" else
               " (the thesis estimates it from plane normals)") + ".")


def experiment_sections(experiment, runs: list, figures: list) -> list[Section]:
    """The sections of an experiment's report (thesis 3.1 / 3.2), the first run in detail.

    Parameters
    ----------
    experiment : eval.experiments.Experiment
    runs : list of ExperimentRun
        One per seed; tables 2-7 and the figures show the first.
    figures : list of eval.figures.FigureOut
        Of the first run.
    """
    from eval.experiments import true_relative_yaw_deg

    run = runs[0]
    result, manifest = run.result, run.manifest
    sections_of = experiment.sections
    by_name = {f.name: f for f in figures}

    def fig(name: str) -> Figure | None:
        f = by_name.get(name)
        if f is None:
            return None
        return Figure(f.name, f"{f.thesis}: {f.caption}" if f.thesis != "-" else f.caption,
                      f.png, f.note)

    setup = Section("Setup", [Paragraph(experiment.title + "."),
                              Paragraph(_setup_paragraph(experiment, run, len(runs)))])

    # Table 2 / 5: initialisation
    rows = []
    for k, frame in enumerate(manifest["frames"]):
        odo = frame["odometry"]
        thesis = experiment.initialisation[k] if k < len(experiment.initialisation) else None
        rows.append([str(k + 1),
                     fmt(list(thesis[0])) if thesis else "-", fmt(thesis[1], 1) if thesis else "-",
                     fmt([round(100 * v, 1) for v in odo["translation_m"]], 1),
                     fmt(float(odo["rotation_deg"]), 1)])
    table = "Table 2" if experiment.name == "exp1" else "Table 5"
    init = Section(f"Initialisation ({sections_of.get('init', '')}, {table})", [Table(
        ["frame", "thesis translation (cm)", "thesis rotation (deg)", "our translation (cm)",
         "our rotation (deg)"], rows)])

    decimation = Section(f"Decimation ({sections_of.get('decimation', '')})", [
        Table(["frame", "faces read", "faces after decimation", "decimation (s)"],
              [[str(k + 1), str(f.n_faces), str(f.n_faces_decimated),
                fmt(f.timings_s.get("decimate"), 2)] for k, f in enumerate(result.frames)])])
    if fig("decimated_points"):
        decimation.blocks.append(fig("decimated_points"))

    # Table 3 / 6: planes per frame
    table = "Table 3" if experiment.name == "exp1" else "Table 6"
    rows = []
    for k, frame in enumerate(result.frames):
        thesis = experiment.thesis_planes[k] if k < len(experiment.thesis_planes) else ()
        ours = "; ".join(fmt([round(v, 4) for v in p], 4) for p in frame.planes)
        rows.append([str(k + 1), str(len(thesis)) if thesis else "-", str(len(frame.planes)),
                     ours, "; ".join(fmt(list(p), 4) for p in thesis)])
    planes = Section(f"Plane extraction ({sections_of.get('planes', '')}, {table})", [
        Paragraph("Planes are [A, B, C, D] in the Kinect camera frame, normalised. Our floor "
                  "comes first where RANSAC found it first; the thesis's order is its own."),
        Table(["frame", "thesis planes", "our planes", "our [A, B, C, D]",
               "thesis [A, B, C, D]"], rows)])
    if fig("planes_per_frame"):
        planes.blocks.append(fig("planes_per_frame"))

    # Table 4 / 7: real vs estimated angle
    table = "Table 4" if experiment.name == "exp1" else "Table 7"
    thesis_est = experiment.thesis_value("estimated_rotation_deg") or []
    thesis_real = experiment.thesis_value("true_rotation_deg") or []
    true_rel = true_relative_yaw_deg(manifest)
    used = [f for f in result.frames if f.skipped is None]
    rows = []
    for k, true in enumerate(true_rel):
        estimated = [r.result.frames[k + 1].estimated_rotation_deg
                     if k + 1 < len(r.result.frames) else None for r in runs]
        errors = [r.score.rotation_error_deg[k] if k < len(r.score.rotation_error_deg) else None
                  for r in runs]
        source = (getattr(result.frames[k + 1], "rotation_from", None)
                  if k + 1 < len(result.frames) else None)
        rows.append([f"{k + 1} to {k + 2}",
                     fmt(thesis_real[k], 1) if k < len(thesis_real) else "-",
                     fmt(thesis_est[k], 4) if k < len(thesis_est) else "-",
                     fmt(true, 2), mean_std(estimated), mean_std(errors), fmt(source)])
    rotation = Section(f"Rotation estimation ({sections_of.get('planes', '')}, {table})", [
        Paragraph("Real angle: the true heading change; estimated: from the normals of the wall "
                  "seen in both frames (thesis 2.5); rotation error: of the rotation the map "
                  f"used (`{result.params.rotation_source}`; the odometry's where no wall "
                  "matched), mean ± spread over the seeds."),
        Table(["frames", "thesis real", "thesis estimated", "our real", "our estimated",
               "our rotation error", "rotation used from (first seed)"], rows)])
    if len(used) < len(result.frames):
        rotation.blocks.append(Paragraph(
            f"{len(result.frames) - len(used)} frame(s) skipped: " + "; ".join(result.warnings)))

    floor = Section(f"Floor identification and merging ({sections_of.get('floor', '')})", [
        Table(["frame", "floor plane [A, B, C, D]", "sensor height (m)", "floor faces",
               "rotation used (deg)", "translation (m)"],
              [[str(k + 1), fmt(f.floor_plane, 4), fmt(f.sensor_height_m), str(f.n_floor_faces),
                fmt(f.rotation_deg, 3), fmt(f.translation_m, 3)]
               for k, f in enumerate(result.frames)])])
    for name in ("region_growing", "merged_frames", "merged_floor"):
        if fig(name):
            floor.blocks.append(fig(name))

    contour = Section(f"Contour extraction and error ({sections_of.get('contour', '')})",
                      [Table(["figure", "thesis", "floorbench (mean ± spread over seeds)"],
                             _metric_rows(experiment, runs))])
    for name in ("binary_image", "contour_pixels", "contour"):
        if fig(name):
            contour.blocks.append(fig(name))

    timings = Section("Running times (Table 9 / 10)", [_timing_table(experiment.name, runs)])
    sections = [setup, init, decimation, planes, rotation, floor, contour]
    rules = rules_section(experiment, runs)
    if rules is not None:
        sections.append(rules)
    sections.append(timings)
    if len(runs) > 1:
        sections.append(seeds_section(runs))
    pose = pose_comparison_section(runs)
    if pose is not None:
        sections.append(pose)
    return sections


#: Rows of the pose comparison, in order, with their labels.
POSE_ROWS = (("true_odometry", "true odometry (the reference)"),
             ("odometry", "noisy odometry, as recorded"),
             ("planes", "pose from planes (--pose planes)"),
             ("icp", "pose from planes + ICP (--pose icp)"))


def pose_comparison_section(runs: list) -> Section | None:
    """The same capture mapped with the noisy odometry, the true odometry and the plane-based
    pose (``metrics.json``'s ``extra.pose_comparison``), mean ± spread over the seeds; None
    when the runs had no odometry noise."""
    from eval.experiments import POSE_COMPARISON_KEYS

    comparisons = [r.score.extra.get("pose_comparison") for r in runs]
    if any(c is None for c in comparisons):
        return None
    rows = [[label] + [mean_std([c[row][key] for c in comparisons]) for key in
                       POSE_COMPARISON_KEYS]
            for row, label in POSE_ROWS if row in comparisons[0]]
    noise = runs[0].manifest.get("odometry_noise") or {}
    described = (f"{100 * noise.get('sigma_translation_m', 0.0):g} cm and "
                 f"{noise.get('sigma_rotation_deg', 0.0):g}° per step")
    if noise.get("drift_scale") or noise.get("drift_rotation_deg"):
        described += (f", drift {noise.get('drift_scale', 0.0):g} of the distance and "
                      f"{noise.get('drift_rotation_deg', 0.0):g}° per step")
    return Section("Pose source with noisy odometry (thesis ch. 4, future work)", [
        Paragraph(f"The same capture (odometry noise {described}) mapped with each pose source; "
                  "the pose from planes should come back to the true odometry's row where "
                  "the frames' planes fix the motion. A component no plane or wall end in "
                  "view fixes stays the odometry's (map.json, frames[].pose). "
                  f"{_rotation_rule(runs[0])}"),
        Table(["pose"] + list(POSE_COMPARISON_KEYS), rows)])


def _rotation_rule(run) -> str:
    """Which rotation the pose comparison's odometry rows used (they keep the run's
    ``--rotation``; only the pose source changes between rows)."""
    rotation = run.score.extra.get("rotation_source", "odometry")
    if rotation == "odometry":
        return "Every row takes its heading from its pose source (`--rotation odometry`)."
    return (f"The odometry rows are not raw odometry: they keep the run's `--rotation "
            f"{rotation}` (the heading from the planes' normals, thesis 2.5), and only the "
            "translation is the odometry's.")


#: Key numbers of an experiment: (label, metrics key, thesis key).
KEY_METRICS = [
    ("boundary_error_cm (primary: every piece and ring, no raster)", "boundary_error_cm", None),
    ("hausdorff95_cm", "hausdorff95_cm", None),
    ("iou", "iou", None),
    ("precision", "precision", None),
    ("recall", "recall", None),
    ("false_floor_m2", "false_floor_m2", None),
    ("coverage", "coverage", None),
    ("contour_error_cm (2.7, mean over grid placements)", "contour_error_cm",
     "contour_error_cm"),
    ("contour_error_std_cm (2.7, spread over placements)", "contour_error_std_cm", None),
    ("contour_error_single_cm (2.7, one placement)", "contour_error_single_cm",
     "contour_error_cm"),
    ("contour_error_subpixel_cm (2.7, sub-pixel contour)", "contour_error_subpixel_cm",
     "contour_error_cm"),
    ("contour_error_exact_cm (map to truth)", "contour_error_exact_cm", None),
    ("gt_to_map_error_cm (truth to map)", "gt_to_map_error_cm", None),
    ("rotation_error_max_deg", "rotation_error_max_deg", "rotation_error_max_deg"),
]

#: The rule sets' rows: (rules, label).
RULES_ROWS = (("floorbench", "floorbench's rules"),
              ("thesis", "thesis's rules (--rules thesis)"))

#: What each rule set's row holds: (key, column header).
RULES_COLUMNS = (("boundary_error_cm", "boundary error (primary)"),
                 ("contour_error_cm", "2.7 mean"),
                 ("contour_error_std_cm", "2.7 spread"),
                 ("contour_error_single_cm", "2.7 one placement"),
                 ("contour_error_imresize_cm", "2.7 imresize"),
                 ("iou", "iou"))

RULES_EXPLAINED = (
    "Which rule gives which number. **floorbench's rules**: a pixel is floor where its centre "
    "lies in a floor triangle, so the raster's floor edge falls where the mesh's edge does on "
    "average; the contour runs along the floor pixels' outer edges (on that edge, not half a "
    "pixel inside it); every piece of the map with its holes is scored against every ring of "
    "the true floor. **The thesis's rules** (2.6 - 2.7): a pixel is floor when it holds a floor "
    "vertex, and a decimated mesh's vertices are centimetres apart on the far floor, so the "
    "image is ragged and gapped at its edges; its back conversion `x = min(x) + p j`, "
    "`y = max(y) - p i` puts every contour point on a pixel's corner, half a pixel off the "
    "pixel's centre towards (max x, min y); only the outer contour of the largest region "
    "counts. The 2.7 metric draws both contours into a 3 cm grid: at one placement of that "
    "grid it moves by up to a pixel's share with where the grid falls (the spread column), so "
    "it is reported as the mean over placements, in the map's frame; the thesis's own "
    "`imresize` of the output contour image onto the true one lays the map raster's extent "
    "onto the truth's, which stretches a map whose extent differs. `boundary_error_cm` uses "
    "no grid at all. The thesis reports one placement of its grid on real data, so none of "
    "these is the same measurement as its figure.")


def rules_section(experiment, runs: list) -> Section | None:
    """Both rule sets' figures (``metrics.json``'s ``extra.rules``), mean ± spread over the
    seeds, beside the thesis's; None when the runs did not compare them."""
    comparisons = [r.score.extra.get("rules") for r in runs]
    if any(c is None for c in comparisons):
        return None
    thesis = experiment.thesis_value("contour_error_cm")
    rows = [[label] + [mean_std([c[rules][key] for c in comparisons]) for key, _ in
                       RULES_COLUMNS] for rules, label in RULES_ROWS]
    rows.append([f"the thesis ({experiment.thesis.get('contour_error_cm', (None, ''))[1]})",
                 "-", "-", "-", fmt(thesis, 2), "-", "-"])
    blocks = [Paragraph(RULES_EXPLAINED),
              Table(["rule set"] + [header for _, header in RULES_COLUMNS], rows,
                    caption="The same capture mapped and scored by each rule set (cm): 2.7 "
                            "mean and spread over 4 x 4 placements of its 3 cm grid in the "
                            "map's frame, at its one placement, and read literally")]
    if thesis is not None:
        own = [sum(c["thesis"][key] for c in comparisons) / len(comparisons)
               for key in ("contour_error_single_cm", "contour_error_imresize_cm",
                           "contour_error_cm")]
        beats = [value <= thesis for value in own]
        verdict = ("beat" if all(beats) else "do not beat" if not any(beats)
                   else "partly beat")
        blocks.append(Paragraph(
            f"Under the thesis's own rules our 2.7 figures ({fmt(own[0], 2)} cm at one "
            f"placement, {fmt(own[1], 2)} cm read literally, {fmt(own[2], 2)} cm over "
            f"placements) {verdict} the thesis's {fmt(thesis, 2)} cm; under floorbench's, "
            f"{mean_std([c['floorbench']['contour_error_cm'] for c in comparisons], 2)} cm "
            f"over placements and a boundary error of "
            f"{mean_std([c['floorbench']['boundary_error_cm'] for c in comparisons], 2)} cm."))
    return Section("Rule sets: floorbench's and the thesis's (2.6 - 2.7)", blocks)


def _metric_rows(experiment, runs: list) -> list[list[str]]:
    rows = []
    for label, key, thesis_key in KEY_METRICS:
        values = [getattr(r.score, key, None) for r in runs]
        thesis = experiment.thesis_value(thesis_key) if thesis_key else None
        rows.append([label, fmt(thesis), mean_std(values)])
    return rows


def key_numbers(experiment, runs: list) -> list[tuple[str, str, str, str]]:
    """``(figure, thesis, source, ours)`` rows for the terminal table."""
    rows = []
    for label, key, thesis_key in KEY_METRICS:
        values = [getattr(r.score, key, None) for r in runs]
        if all(v is None for v in values):
            continue
        entry = experiment.thesis.get(thesis_key) if thesis_key else None
        rows.append((key, fmt(entry[0]) if entry else "-", entry[1] if entry else "-",
                     mean_std(values)))
    first = runs[0].result
    for key, ours in (("n_frames", len(first.frames)),
                      ("planes_per_frame", [len(f.planes) for f in first.frames]),
                      ("estimated_rotation_deg",
                       [f.estimated_rotation_deg for f in first.frames[1:]])):
        entry = experiment.thesis.get(key)
        rows.append((key, fmt(entry[0], 2) if entry else "-", entry[1] if entry else "-",
                     fmt(ours, 2)))
    return rows


def _per_frame_stage(runs: list, stage: str) -> float:
    values = []
    for run in runs:
        per_frame = run.result.timings_s["per_frame"]
        values.append(sum(t.get(stage, 0.0) for t in per_frame) / max(1, len(per_frame)))
    return sum(values) / len(values)


TABLE9_STAGES = [("read", "reading of file"), ("decimate", "decimation"), ("ransac", "RANSAC"),
                 ("region_growing", "region growing"), ("merge", "merge"),
                 ("common_points", "common-point removal (2.8)")]


def _timing_table(name: str, runs: list) -> Table:
    from eval.experiments import THESIS_TABLE9, THESIS_TABLE10

    thesis = THESIS_TABLE9.get(name, {})
    rows = []
    total = 0.0
    for stage, label in TABLE9_STAGES:
        ours = _per_frame_stage(runs, stage)
        total += ours
        rows.append([f"{label} (per frame)", fmt(thesis.get(stage), 3), fmt(ours, 3)])
    rows.append(["total per frame", fmt(thesis.get("total"), 1), fmt(total, 3)])
    contour_and_error = sum(r.result.timings_s["total"].get("contour", 0.0) + r.wall_s["score"]
                            for r in runs) / len(runs)
    rows.append(["contour extraction and error (Table 10)", fmt(THESIS_TABLE10.get(name), 1),
                 fmt(contour_and_error, 3)])
    return Table(["stage", "thesis (s, AMD FX-6300, MATLAB)", "floorbench (s)"], rows)


def seeds_section(runs: list) -> Section:
    """One row per seed of the key numbers."""
    keys = ["boundary_error_cm", "hausdorff95_cm", "iou", "contour_error_cm",
            "contour_error_single_cm", "contour_error_subpixel_cm", "false_floor_m2",
            "rotation_error_max_deg"]
    rows = [[str(r.seed)] + [fmt(getattr(r.score, k, None)) for k in keys] for r in runs]
    rows.append(["mean ± std"] + [mean_std([getattr(r.score, k, None) for r in runs])
                                  for k in keys])
    return Section(f"Seeds ({len(runs)})", [Table(["seed"] + keys, rows)])


# ----------------------------------------------------------------------------- Table 8 and 9


#: Table 8's trend checks: (key, rules or None, caption).
TABLE8_TRENDS = (
    ("boundary_error_cm", None, "The thesis's trends, primary score (boundary_error_cm)"),
    ("contour_error_cm", None, "The thesis's trends, 2.7 mean over the truth grid's placements"),
    ("contour_error_phase_mean_cm", None,
     "The thesis's trends, 2.7 averaged over grid phases of the map raster too"),
    ("contour_error_single_cm", "thesis",
     "The thesis's trends, thesis's rules, 2.7 at one placement"),
    ("contour_error_imresize_cm", "thesis",
     "The thesis's trends, thesis's rules, 2.7 read literally (imresize)"),
    ("contour_error_cm", "thesis",
     "The thesis's trends, thesis's rules, 2.7 mean over placements"),
)


def _cell_value(cell, key: str, rules: str | None):
    return cell.score.get(key) if rules is None else cell.rules_value(rules, key)


def table8_sections(cells_per_seed: list[list], setup: str) -> list[Section]:
    """Table 8: every (faces, pixel) cell, our errors beside the thesis's, and its trends.

    Parameters
    ----------
    cells_per_seed : list of list of Table8Cell
        One grid per seed, the same cells in the same order.
    setup : str
        A paragraph on what was run.
    """
    from eval.experiments import Table8Cell, table8_trends

    first = cells_per_seed[0]
    rows = []
    subpixel_known = all(c.contour_error_subpixel_cm is not None
                         for cells in cells_per_seed for c in cells)
    at_or_below = []
    for index, cell in enumerate(first):
        seeds = [cells[index] for cells in cells_per_seed]
        sub_values = [c.contour_error_subpixel_cm for c in seeds]
        if subpixel_known and cell.thesis_cm is not None:
            at_or_below.append(sum(sub_values) / len(sub_values) <= cell.thesis_cm)
        rows.append([str(cell.faces), f"{100 * cell.pixel_size_m:g} cm", fmt(cell.thesis_cm, 2),
                     mean_std([c.boundary_error_cm for c in seeds], 2),
                     mean_std([c.contour_error_cm for c in seeds], 2),
                     mean_std([c.contour_error_phase_mean_cm for c in seeds], 2),
                     mean_std(sub_values, 2),
                     mean_std([c.rules_value("thesis", "contour_error_single_cm")
                               for c in seeds], 2),
                     mean_std([c.rules_value("thesis", "contour_error_imresize_cm")
                               for c in seeds], 2),
                     mean_std([c.rules_value("thesis", "contour_error_cm") for c in seeds], 2),
                     mean_std([c.score.get("iou") for c in seeds], 3)])
    blocks = [Paragraph(setup), Table(
        ["faces", "pixel size", "thesis error (cm)", "boundary_error_cm (primary)",
         "2.7, mean over placements (cm)", "2.7, map raster phases too (cm)",
         "2.7, sub-pixel contour (cm)", "thesis's rules: 2.7 one placement (cm)",
         "thesis's rules: 2.7 imresize (cm)", "thesis's rules: 2.7 mean (cm)", "iou"], rows,
        caption="Table 8: errors by faces after decimation and pixel size; floorbench's rules "
                "unless named")]
    for key, rules, caption in TABLE8_TRENDS:
        if any(_cell_value(c, key, rules) is None for cells in cells_per_seed for c in cells):
            continue
        trend_rows = []
        for seed_index, cells in enumerate(cells_per_seed):
            trends = table8_trends(cells, key, rules)
            trend_rows.append([str(seed_index), fmt(trends["grows_with_pixel"]),
                               fmt(trends["more_faces_no_worse"])])
        if len(cells_per_seed) > 1:
            mean_cells = [Table8Cell(c.faces, c.pixel_size_m, c.thesis_cm, {key: sum(
                _cell_value(cells[i], key, rules) for cells in cells_per_seed)
                / len(cells_per_seed)}) for i, c in enumerate(first)]
            trends = table8_trends(mean_cells, key)
            trend_rows.append(["mean", fmt(trends["grows_with_pixel"]),
                               fmt(trends["more_faces_no_worse"])])
        blocks.append(Table(["seed #", "error grows with pixel size at every face count",
                             "most faces no worse than fewest at every pixel size"], trend_rows,
                            caption=caption))
    blocks.append(Paragraph(
        "The thesis's binary image starts at the floor's min(x) and max(y), so one pixel "
        "edge sits on the floor's extreme points and where the others fall is luck; its 3 cm "
        "truth grid adds the same luck again. The 2.7 columns here are means over placements "
        "of the truth grid (and, in the map-raster column, of the map's raster grid too); "
        "their spreads are in metrics.json. The map-raster column is the larger: the "
        "thesis's own placement starts the grid at the floor's min(x) and max(y), which for "
        "walls parallel to the map's axes puts a pixel edge on two of them, where an "
        "arbitrary placement leaves each wall anywhere in a pixel (a quarter pixel of error "
        "on average). " + RULES_EXPLAINED))
    if subpixel_known:
        blocks.append(Paragraph(
            f"Sub-pixel contour at or below the thesis's value in {sum(at_or_below)} of "
            f"{len(at_or_below)} cells (mean over seeds)."))
    else:
        blocks.append(Paragraph("The mapper wrote no sub-pixel contour: its column is empty."))
    return [Section("Table 8: experimenting with parameters (3.2.6)", blocks)]


def table9_sections(runs_by_experiment: dict) -> list[Section]:
    """Tables 9 and 10: time per stage per frame, beside the thesis's, for each experiment."""
    sections = []
    for name, runs in runs_by_experiment.items():
        run = runs[0]
        sensor = run.manifest["sensor"]
        sections.append(Section(f"{name}: running times (Tables 9 and 10)", [
            Paragraph(f"{len(run.result.frames)} frames at {sensor.get('width')}x"
                      f"{sensor.get('height')}, {run.result.params.decimation.target_faces} "
                      f"faces, mean over {len(runs)} seed(s); capture (rendering) took "
                      f"{fmt(sum(r.wall_s['capture'] for r in runs) / len(runs), 2)} s. The "
                      "thesis ran MATLAB on an AMD FX-6300."),
            _timing_table(name, runs)]))
    return sections
