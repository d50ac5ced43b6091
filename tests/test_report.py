"""The report writer: Markdown and self-contained HTML, the Table 8 write-up."""

import base64

from eval.experiments import Table8Cell, table8_trends
from eval.report import (
    Figure,
    Paragraph,
    Section,
    Table,
    fmt,
    mean_std,
    render_html,
    render_markdown,
    table8_sections,
    write_report,
)

PNG = b"\x89PNG\r\n\x1a\nnot really a picture"


def sections():
    return [Section("Contour <error>", [
        Paragraph("The thesis's error is `contour_error_cm`."),
        Table(["figure", "thesis", "ours"], [["contour_error_cm", "1.340", "0.9 | 1"]],
              caption="key numbers"),
        Figure("contour", "Fig. 44: the contour", PNG),
        Figure("merged_floor", "Fig. 41: merged floor", None, note="not drawn: no artifacts"),
    ])]


def test_markdown_has_headings_tables_and_figure_links():
    md = render_markdown("exp2", sections())
    assert md.startswith("# exp2\n")
    assert "## Contour <error>" in md
    assert ("| figure | thesis | ours |\n|---|---|---|\n"
            "| contour_error_cm | 1.340 | 0.9 \\| 1 |") in md
    assert "![Fig. 44: the contour](figures/contour.png)" in md
    # a figure that could not be drawn keeps its caption and says why, without a broken link
    assert "figures/merged_floor.png" not in md
    assert "*Fig. 41: merged floor* — not drawn: no artifacts" in md


def test_html_embeds_the_figures_and_escapes_text():
    page = render_html("exp2", sections())
    assert "data:image/png;base64," + base64.b64encode(PNG).decode() in page
    assert page.count("<img ") == 1
    assert "<h2>Contour &lt;error&gt;</h2>" in page
    assert "<code>contour_error_cm</code>" in page
    assert "<td>0.9 | 1</td>" in page
    assert "src='figures/" not in page          # self-contained: nothing linked


def test_write_report_writes_both_files_and_the_figures(tmp_path):
    md_path, html_path = write_report(tmp_path / "out", "exp2", sections())
    assert md_path.read_text() == render_markdown("exp2", sections())
    assert html_path.read_text() == render_html("exp2", sections())
    assert (tmp_path / "out" / "figures" / "contour.png").read_bytes() == PNG
    assert not (tmp_path / "out" / "figures" / "merged_floor.png").exists()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["figures", "report.html",
                                                                     "report.md"]


def test_numbers_are_formatted_with_their_spread():
    assert fmt(None) == "-" and fmt(1.23456) == "1.235" and fmt([1.0, 2]) == "[1.000, 2]"
    assert fmt(True) == "yes"
    assert mean_std([1.0, 3.0]) == "2.000 ± 1.414"
    assert mean_std([0.5]) == "0.500"
    assert mean_std([None, None]) == "-"


def grid(errors: dict, subpixel: dict | None = None, thesis_rules: dict | None = None) -> list:
    return [Table8Cell(f, p, {(1000, 0.05): 3.75, (1000, 0.1): 4.68, (6000, 0.05): 1.34,
                              (6000, 0.1): 3.30}[(f, p)],
                       {"contour_error_cm": e, "contour_error_exact_cm": e, "iou": 0.9,
                        "boundary_error_cm": e / 2,
                        "contour_error_subpixel_cm": None if subpixel is None
                        else subpixel[(f, p)],
                        **({} if thesis_rules is None else {"rules": {"thesis": {
                            "contour_error_single_cm": thesis_rules[(f, p)],
                            "contour_error_imresize_cm": thesis_rules[(f, p)] + 1.0,
                            "contour_error_cm": thesis_rules[(f, p)] - 0.5}}})})
            for (f, p), e in errors.items()]


def test_table8_trends_are_checked_cell_by_cell():
    good = grid({(1000, 0.05): 1.0, (1000, 0.1): 2.0, (6000, 0.05): 0.8, (6000, 0.1): 1.9})
    assert table8_trends(good) == {"grows_with_pixel": True, "more_faces_no_worse": True}
    flat = grid({(1000, 0.05): 1.0, (1000, 0.1): 1.0, (6000, 0.05): 1.2, (6000, 0.1): 1.9})
    assert table8_trends(flat) == {"grows_with_pixel": False, "more_faces_no_worse": False}
    # no sub-pixel contour: its trends cannot hold
    assert table8_trends(good, "contour_error_subpixel_cm")["grows_with_pixel"] is False


def test_table8_section_sets_our_errors_beside_the_thesis():
    errors = {(1000, 0.05): 1.0, (1000, 0.1): 2.0, (6000, 0.05): 0.8, (6000, 0.1): 1.9}
    sub = {(1000, 0.05): 0.5, (1000, 0.1): 5.0, (6000, 0.05): 0.4, (6000, 0.1): 0.9}
    seeds = [grid(errors, sub), grid({k: v + 0.2 for k, v in errors.items()}, sub)]
    [section] = table8_sections(seeds, "two seeds")
    md = render_markdown("t8", [section])
    # primary (half the error here), 2.7 mean, map-raster phases (not measured), sub-pixel,
    # the thesis's rules (not measured)
    assert "| 1000 | 5 cm | 3.75 | 0.55 ± 0.07 | 1.10 ± 0.14 | - | 0.50 ± 0.00 | - | - | - |" \
        in md
    # 5.0 > 4.68 in one cell: three of four at or below the thesis
    assert "at or below the thesis's value in 3 of 4 cells" in md
    # two trend tables (primary, 2.7 mean), each two seeds and the mean, all holding
    assert md.count("| yes | yes |") == 6 and md.count("| mean | yes | yes |") == 2
    assert "averaged over grid phases" not in md  # not measured: no such table
    assert "thesis's rules, 2.7 at one placement" not in md


def test_table8_section_checks_the_trends_of_each_rule_set():
    errors = {(1000, 0.05): 1.0, (1000, 0.1): 2.0, (6000, 0.05): 0.8, (6000, 0.1): 2.1}
    # the thesis's placement says 6000 faces are worse at 10 cm; over placements they are not
    phased = {(1000, 0.05): 1.2, (1000, 0.1): 2.4, (6000, 0.05): 1.1, (6000, 0.1): 2.3}
    # by the thesis's rules, 6000 faces are better everywhere but the error shrinks at 10 cm
    thesis = {(1000, 0.05): 3.0, (1000, 0.1): 2.9, (6000, 0.05): 2.0, (6000, 0.1): 1.9}
    cells = grid(errors, thesis_rules=thesis)
    for cell in cells:
        cell.score["contour_error_phase_mean_cm"] = phased[(cell.faces, cell.pixel_size_m)]
    [section] = table8_sections([cells], "one seed")
    md = render_markdown("t8", [section])
    assert "| 6000 | 10 cm | 3.30 | 1.05 | 2.10 | 2.30 | - | 1.90 | 2.90 | 1.40 | 0.900 |" in md
    chunks = md.split("*The thesis's trends, ")
    by_caption = {chunk.split("*")[0]: chunk for chunk in chunks[1:]}
    assert "| 0 | yes | no |" in by_caption["2.7 mean over the truth grid's placements"]
    assert "| 0 | yes | yes |" in by_caption["2.7 averaged over grid phases of the map raster too"]
    for caption in ("thesis's rules, 2.7 at one placement",
                    "thesis's rules, 2.7 read literally (imresize)",
                    "thesis's rules, 2.7 mean over placements"):
        assert "| 0 | no | yes |" in by_caption[caption]
