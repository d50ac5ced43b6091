"""The headings of a capture's used frames by one least-squares solve over the chain (issue 19).

The pose extension measures heading changes between frames in two ways: the odometry's step
between consecutive used frames, and the walls two frames share (the thesis's angle between
the normals of one wall both frames see, 2.5, or the plane pose's rotation, ch. 4), between
consecutive frames or across the chain (a wall the map already holds). Each is a *link*
``theta_later - theta_earlier = delta_deg`` with a standard deviation ``sigma_deg``.

The rule: **the headings are those that minimise the sum of the links' squared residuals, each
divided by its variance, with the first used frame's heading fixed, the links being the walls'
heading change on each step whose two frames' walls fix it, the odometry's on every other step,
and the walls' between each frame and every earlier one it shares a wall with**
(``PoseParams.chain_links``). A step whose frames share no wall with any frame (the office's
and the U-room's first steps, issue 19) has only its odometry link and keeps the odometry's
step unless a loop through it closes: no plane can do better there. A chain without loops
(every frame linked only to the one before) is the chain itself, unchanged.

With the odometry's heading error independent from step to step and the same on every step,
a loop's misfit is shared by its odometry steps equally (more to a step over skipped frames),
the wall links taking ``sigma_walls^2 / sigma_odometry^2`` as much each. Before a wall link
across the chain joins, :func:`link_innovation` compares it with what the links so far
predict; one further off than ``gate`` of its standard deviations (the walls are not the same
surface) is left out (``PoseParams.link_gate_sigma``).

With a pose from planes the translations follow by the same rule, given the solved headings
(:func:`solve_translations`, ``PoseParams.chain_translations``): a step's walls fix the
directions across them (``wall_offset_sigma_m``), the odometry's step the others
(``odometry_translation_sigma_m``), and the walls a frame shares with an earlier one across
the chain the directions across those walls.

:class:`HeadingChain` keeps the links of a capture's used frames as they are mapped
(:func:`mapping.pipeline.map_capture`) and turns, and with a pose from planes moves, the frames
to the solved headings each time a frame brings links across the chain.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from mapping.merge import rotation_z
from mapping.params import PipelineParams
from mapping.pose_step import moved_in_map, odometry_step
from mapping.results import FrameResult, PreviousFrame

__all__ = ["HeadingChain", "HeadingLink", "TranslationLink", "link_innovation", "solve_headings",
           "solve_translations", "translation_innovation"]

#: What measured a link: the odometry's step, or walls both frames share.
LINK_SOURCES = ("odometry", "walls")


@dataclass(frozen=True)
class HeadingLink:
    """One measured heading change between two used frames.

    Attributes
    ----------
    earlier, later : int
        The frames' places among the used frames (``earlier < later``).
    delta_deg : float, degrees
        ``theta_later - theta_earlier`` as measured.
    sigma_deg : float, degrees
        Its standard deviation (> 0).
    source : {"odometry", "walls"}
    """

    earlier: int
    later: int
    delta_deg: float
    sigma_deg: float
    source: str

    def __post_init__(self) -> None:
        _check_link(self, "delta_deg", "sigma_deg")


def _check_link(link, value_name: str, sigma_name: str) -> None:
    """The checks a :class:`HeadingLink` and a :class:`TranslationLink` share."""
    kind = type(link).__name__
    for name in ("earlier", "later"):
        value = getattr(link, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
            raise ValueError(f"{kind}.{name} must be an int >= 0, got {value!r}")
    if link.earlier >= link.later:
        raise ValueError(f"{kind}.earlier must be < later, got {link.earlier!r} and "
                         f"{link.later!r}")
    value, sigma = getattr(link, value_name), getattr(link, sigma_name)
    if not math.isfinite(value):
        raise ValueError(f"{kind}.{value_name} must be finite, got {value!r}")
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"{kind}.{sigma_name} must be a finite number > 0, got {sigma!r}")
    if link.source not in LINK_SOURCES:
        raise ValueError(f"{kind}.source must be one of {LINK_SOURCES}, got {link.source!r}")


def _wrap_deg(angle):
    return (np.asarray(angle, dtype=np.float64) + 180.0) % 360.0 - 180.0


def _system(n_frames: int, links: list[HeadingLink], headings: np.ndarray):
    """The weighted rows of the corrections to ``headings`` (frame 0 fixed): ``(A, b)`` with
    ``A (m, n - 1)`` and ``b (m,)``, each row divided by its link's sigma."""
    a = np.zeros((len(links), n_frames - 1))
    b = np.zeros(len(links))
    for row, link in enumerate(links):
        if link.later >= n_frames:
            raise ValueError(f"links[{row}].later must be < n_frames = {n_frames}, got "
                             f"{link.later!r}")
        if link.earlier > 0:
            a[row, link.earlier - 1] = -1.0 / link.sigma_deg
        a[row, link.later - 1] = 1.0 / link.sigma_deg
        # the misfit as wrapped (the headings are unwrapped reals, a link's delta may differ
        # by a whole turn), the system linear in the corrections
        b[row] = _wrap_deg(link.delta_deg - (headings[link.later] - headings[link.earlier])) \
            / link.sigma_deg
    return a, b


def _checked(headings, links) -> tuple[np.ndarray, list[HeadingLink]]:
    headings = np.asarray(headings, dtype=np.float64)
    if headings.ndim != 1 or len(headings) < 1 or not np.all(np.isfinite(headings)):
        raise ValueError(f"headings must be a non-empty 1-d array of finite degrees, got shape "
                         f"{headings.shape}")
    links = list(links)
    for k, link in enumerate(links):
        if not isinstance(link, HeadingLink):
            raise TypeError(f"links[{k}] must be a HeadingLink, got {type(link).__name__}")
    linked = {link.later for link in links}
    missing = [k for k in range(1, len(headings)) if k not in linked]
    if missing:
        raise ValueError(f"frame {missing[0]} has no link to an earlier frame")
    return headings, links


def solve_headings(headings, links) -> np.ndarray:
    """The least-squares headings of a chain of used frames (see the module docstring).

    Parameters
    ----------
    headings : (n,) float, degrees
        The frames' headings so far (the first is kept; the others only set which whole turn
        each solved heading is given in).
    links : list of HeadingLink
        Every frame after the first needs one to an earlier frame (its odometry step at least).

    Returns
    -------
    (n,) float, degrees
        ``headings[0]`` and the headings minimising ``sum ((theta_j - theta_i - delta) /
        sigma)^2`` over the links.

    Raises
    ------
    ValueError
        When a frame has no link to an earlier one, or a link names a frame beyond ``n``.

    Examples
    --------
    Two odometry steps of 10 deg (sigma 2) and a wall link from frame 0 to frame 2 of 14 deg
    (sigma 0.2): the 6 deg misfit goes to the steps, 100 : 100 : 1 against the wall.

    >>> links = [HeadingLink(0, 1, 10.0, 2.0, "odometry"),
    ...          HeadingLink(1, 2, 10.0, 2.0, "odometry"),
    ...          HeadingLink(0, 2, 14.0, 0.2, "walls")]
    >>> solve_headings([0.0, 10.0, 20.0], links).round(4).tolist()
    [0.0, 7.0149, 14.0299]
    """
    headings, links = _checked(headings, links)
    if len(headings) == 1:
        return headings.copy()
    a, b = _system(len(headings), links, headings)
    correction = np.linalg.lstsq(a, b, rcond=None)[0]
    return np.concatenate([headings[:1], headings[1:] + correction])


def link_innovation(headings, links, candidate: HeadingLink) -> tuple[float, float]:
    """How far a new link is from what the links so far say, and that difference's standard
    deviation.

    Parameters
    ----------
    headings : (n,) float, degrees
        The headings :func:`solve_headings` gives for ``links`` (``n > candidate.later``).
    links : list of HeadingLink
    candidate : HeadingLink

    Returns
    -------
    innovation_deg : float, degrees
        ``candidate.delta_deg - (theta_later - theta_earlier)``, wrapped to [-180, 180).
    sd_deg : float, degrees
        ``sqrt(sigma^2 + var(theta_later - theta_earlier))``, the variance from the links'
        (the inverse of the normal equations' matrix).
    """
    headings, links = _checked(headings, links)
    if not isinstance(candidate, HeadingLink):
        raise TypeError(f"candidate must be a HeadingLink, got {type(candidate).__name__}")
    if candidate.later >= len(headings):
        raise ValueError(f"candidate.later must be < {len(headings)}, got {candidate.later!r}")
    a, _ = _system(len(headings), links, headings)
    covariance = np.linalg.inv(a.T @ a)
    e = np.zeros(len(headings) - 1)
    if candidate.earlier > 0:
        e[candidate.earlier - 1] = -1.0
    e[candidate.later - 1] = 1.0
    innovation = float(_wrap_deg(candidate.delta_deg - (headings[candidate.later]
                                                        - headings[candidate.earlier])))
    return innovation, math.sqrt(candidate.sigma_deg ** 2 + float(e @ covariance @ e))


@dataclass(frozen=True)
class TranslationLink:
    """One measured component of the translation between two used frames.

    Attributes
    ----------
    earlier, later : int
        The frames' places among the used frames (``earlier < later``).
    direction : (2,) tuple of float
        A unit direction in ``earlier``'s levelled frame.
    offset_m : float, metres
        ``direction . R(-theta_earlier) (t_later - t_earlier)`` as measured.
    sigma_m : float, metres
        Its standard deviation (> 0).
    source : {"odometry", "walls"}
    """

    earlier: int
    later: int
    direction: tuple
    offset_m: float
    sigma_m: float
    source: str

    def __post_init__(self) -> None:
        _check_link(self, "offset_m", "sigma_m")
        d = np.asarray(self.direction, dtype=np.float64)
        if d.shape != (2,) or not np.all(np.isfinite(d)) or abs(np.linalg.norm(d) - 1) > 1e-6:
            raise ValueError(f"TranslationLink.direction must be a unit (dx, dy), got "
                             f"{self.direction!r}")


def solve_translations(headings, translations, links) -> np.ndarray:
    """The least-squares translations of a chain of used frames given their headings.

    Parameters
    ----------
    headings : (n,) float, degrees
        The frames' headings (solved first, :func:`solve_headings`): each link's direction
        turns into the map frame with its earlier frame's.
    translations : (n, 2) float, metres
        The first is kept.
    links : list of TranslationLink
        Together they must fix both horizontal directions of every frame after the first.

    Returns
    -------
    (n, 2) float, metres
        ``translations[0]`` and the translations minimising ``sum ((u_i . (t_j - t_i) -
        offset) / sigma)^2``, ``u_i`` the direction turned by ``theta_i``.

    Raises
    ------
    ValueError
        When the links leave a frame's translation open.
    """
    headings, translations = _checked_translations(headings, translations)
    n = len(headings)
    if n == 1:
        return translations.copy()
    a, b = _translation_system(headings, translations, links)
    if np.linalg.matrix_rank(a) < 2 * (n - 1):
        raise ValueError("the links leave a frame's translation open")
    solved = np.linalg.lstsq(a, b, rcond=None)[0].reshape(n - 1, 2)
    return np.concatenate([translations[:1], solved])


def translation_innovation(headings, translations, links, candidate: TranslationLink
                           ) -> tuple[float, float]:
    """:func:`link_innovation` for a translation link: how far ``candidate`` is from the
    ``translations`` the ``links`` give (metres), and that misfit's standard deviation."""
    headings, translations = _checked_translations(headings, translations)
    a, _ = _translation_system(headings, translations, list(links))
    row, _ = _translation_system(headings, translations, [candidate])
    covariance = np.linalg.inv(a.T @ a)
    e = row[0] * candidate.sigma_m
    u = e[2 * (candidate.later - 1):2 * candidate.later]
    predicted = u @ (translations[candidate.later] - translations[candidate.earlier])
    return (float(candidate.offset_m - predicted),
            math.sqrt(candidate.sigma_m ** 2 + float(e @ covariance @ e)))


def _checked_translations(headings, translations) -> tuple[np.ndarray, np.ndarray]:
    headings = np.asarray(headings, dtype=np.float64)
    translations = np.asarray(translations, dtype=np.float64)
    n = len(headings)
    if translations.shape != (n, 2) or not np.all(np.isfinite(translations)):
        raise ValueError(f"translations must be finite ({n}, 2) metres, got shape "
                         f"{translations.shape}")
    return headings, translations


def _translation_system(headings: np.ndarray, translations: np.ndarray, links: list):
    """The weighted rows of the translations after the first: ``(A (m, 2 (n - 1)), b (m,))``."""
    n = len(headings)
    a = np.zeros((len(links), 2 * (n - 1)))
    b = np.zeros(len(links))
    for row, link in enumerate(links):
        if not isinstance(link, TranslationLink):
            raise TypeError(f"links[{row}] must be a TranslationLink, got "
                            f"{type(link).__name__}")
        if link.later >= n:
            raise ValueError(f"links[{row}].later must be < {n}, got {link.later!r}")
        u = rotation_z(headings[link.earlier])[:2, :2] @ np.asarray(link.direction) / link.sigma_m
        a[row, 2 * (link.later - 1):2 * link.later] = u
        if link.earlier > 0:
            a[row, 2 * (link.earlier - 1):2 * link.earlier] = -u
        b[row] = link.offset_m / link.sigma_m + (u @ translations[0] if link.earlier == 0
                                                 else 0.0)
    return a, b


#: ``rotation_from`` of a step whose heading change the walls of its two frames measured.
WALL_HEADINGS = ("planes", "pose_planes", "icp")

#: Turns (degrees) and shifts (metres) smaller than these are rounding, not moves: the frame
#: stays as it was.
_NO_TURN_DEG = 1e-9
_NO_SHIFT_M = 1e-9


class HeadingChain:
    """The heading (and with a chained pose, translation) links of a capture's used frames
    so far, solved by least squares over the chain whenever a frame brings links across it
    (see the module docstring).

    Parameters
    ----------
    params : PipelineParams
        ``PoseParams.odometry_heading_sigma_deg`` (unless ``odometry_noise`` gives it),
        ``wall_heading_sigma_deg``, ``link_gate_sigma``; with ``pose_source`` planes or icp
        the frames' translations are chained and, with ``PoseParams.chain_translations``,
        solved the same way after the headings (``odometry_translation_sigma_m``, ``wall_offset_sigma_m``), else they move
        with their steps as the headings turn them; with the odometry's translations
        (``rotation_source="planes"`` alone) they stay.
    odometry_noise : dict, optional
        The capture manifest's ``odometry_noise`` (``{"sigma_rotation_deg",
        "sigma_translation_m", ...}``): the odometry links' errors where it records them.
    """

    def __init__(self, params: PipelineParams, odometry_noise: dict | None = None) -> None:
        if not isinstance(params, PipelineParams):
            raise TypeError(f"params must be a PipelineParams, got {type(params).__name__}")
        self.params = params
        #: The odometry's heading and translation error per capture step the odometry links
        #: are weighted by: the capture's own (``odometry_noise`` of a simulated capture's
        #: manifest, ``sigma_rotation_deg`` / ``sigma_translation_m`` when > 0), else
        #: ``PoseParams.odometry_heading_sigma_deg`` / ``odometry_translation_sigma_m``.
        self.odometry_sigma_deg = _recorded(odometry_noise, "sigma_rotation_deg",
                                            params.pose.odometry_heading_sigma_deg)
        self.odometry_sigma_m = _recorded(odometry_noise, "sigma_translation_m",
                                          params.pose.odometry_translation_sigma_m)
        self.headings: list[float] = []
        self.links: list[HeadingLink] = []
        self.translations: list[tuple] = []
        self.translation_links: list[TranslationLink] = []
        self._readings: list = []          # per used frame, its capture reading
        self._indices: list[int] = []      # ... and its place in the capture

    @property
    def _solves_translations(self) -> bool:
        return self.params.pose_source != "odometry" and self.params.pose.chain_translations

    def step_link(self, index: int, frame, result: FrameResult) -> HeadingLink:
        """The link of a new used frame to the one before it: the walls' heading change where
        the walls of the two frames fixed the step (``rotation_from`` in ``WALL_HEADINGS``),
        else the odometry's, its sigma growing with the capture steps it spans."""
        p, pose = len(self.headings), self.params.pose
        if result.rotation_from in WALL_HEADINGS:
            return HeadingLink(p - 1, p, float(result.rotation_deg - self.headings[-1]),
                               pose.wall_heading_sigma_deg, "walls")
        steps = index - self._indices[-1]
        return HeadingLink(p - 1, p, float(frame.rotation_deg - self._readings[-1].rotation_deg),
                           self.odometry_sigma_deg * math.sqrt(steps), "odometry")

    def step_translation_links(self, index: int, frame, result: FrameResult
                               ) -> list[TranslationLink]:
        """The translation links of a new used frame's step: the directions its walls fixed
        (``pose["translation_components"]`` from ``"walls"`` or ``"wall_ends"``, from the frame
        it was placed from), the odometry's step from the frame before for the others (both
        directions for ``rotation_from="map_walls"``, whose other directions were predicted
        from it), its sigma growing with the capture steps it spans."""
        p, pose = len(self.headings), self.params.pose
        record = result.pose or {}
        relative = np.asarray((record.get("relative_levelled") or {}).get(
            "translation_m", [0.0, 0.0, 0.0]), dtype=np.float64)[:2]
        reference = p - _placed_from(result)
        steps = index - self._indices[-1]
        odometry = odometry_step(self._readings[-1], frame)[1][:2]
        sigma = self.odometry_sigma_m * math.sqrt(steps)
        links = []
        for component in record.get("translation_components") or []:
            direction = np.asarray(component["direction"], dtype=np.float64)
            if abs(direction[2]) > 0.5:                 # the floor's: the vertical
                continue
            d = tuple(float(v) for v in direction[:2])
            if component["from"] in ("walls", "wall_ends"):
                links.append(TranslationLink(reference, p, d, float(np.dot(d, relative)),
                                             pose.wall_offset_sigma_m, "walls"))
            elif reference == p - 1:
                # the odometry's step there (or ICP's refinement of it), as the step used it
                links.append(TranslationLink(p - 1, p, d, float(np.dot(d, relative)), sigma,
                                             "odometry"))
        if reference != p - 1 or not links:
            links += [TranslationLink(p - 1, p, d, float(np.dot(d, odometry)), sigma,
                                      "odometry") for d in ((1.0, 0.0), (0.0, 1.0))]
        return links

    def add(self, index: int, frame, result: FrameResult, previous: PreviousFrame | None,
            unremoved: list, notes: list) -> tuple[PreviousFrame | None, FrameResult]:
        """Link a new used frame (before its common points are removed) and, when its walls
        link it across the chain (``result.pose["heading_links"]``), solve the chain and move
        the frames.

        Parameters
        ----------
        index : int
            The frame's place in the capture.
        frame : mapping.capture_io.FrameInput
        result : FrameResult
        previous : PreviousFrame or None
            The previous used frame (its ``earlier`` the ones before).
        unremoved : list of (int, FrameResult)
            The used frames so far before 2.8, in order; the moved ones are replaced in place.
        notes : list of str
            A link the gate leaves out is noted here.

        Returns
        -------
        previous : PreviousFrame or None
            With the moved frames' results.
        result : FrameResult
            The frame, turned and moved to its solved heading; ``pose["heading_links"][k]``
            gains ``used``, ``innovation_deg`` and ``sd_deg`` (and with
            ``chain_translations`` its ``translation_fixed`` entries ``used``, ``innovation_m``
            and ``sd_m``).
        """
        if not self.headings:
            self._append(index, frame, result)
            return previous, result
        p, pose = len(self.headings), self.params.pose
        records = [dict(r) for r in (result.pose or {}).get("heading_links") or []]
        step = self.step_link(index, frame, result)
        self.links.append(step)
        # what constrains the step's heading change: its walls, or (sharing none with the
        # frame before) the odometry's step, kept unless a loop through it closes
        result = dataclasses.replace(result, pose={**result.pose, "step_link": {
            "source": step.source, "heading_change_deg": step.delta_deg,
            "sigma_deg": step.sigma_deg}})
        step_translations = (self.step_translation_links(index, frame, result)
                             if self._solves_translations else [])
        self._append(index, frame, result)
        if not records:
            self.translation_links += step_translations
            return previous, result
        solved = solve_headings(self.headings, self.links)
        for record in records:
            link = HeadingLink(p - record["frames_back"], p, record["heading_change_deg"],
                               pose.wall_heading_sigma_deg, "walls")
            innovation, sd = link_innovation(solved, self.links, link)
            used = abs(innovation) <= pose.link_gate_sigma * sd
            record.update(used=bool(used), innovation_deg=innovation, sd_deg=sd)
            if used:
                self.links.append(link)
                solved = solve_headings(solved, self.links)
            else:
                notes.append(f"frame {index} ({frame.file}): the walls shared with "
                             f"{record['file']} ({record['frames_back']} used frames back) "
                             f"left out of the chain's headings: {innovation:+.2f} deg from "
                             f"the chain's, more than {pose.link_gate_sigma:g} x its "
                             f"{sd:.2f} deg")
        translations = None
        if self._solves_translations:
            anchor = p - _placed_from(result)
            if anchor != p - 1 and not any(r["used"] for r in records
                                           if p - r["frames_back"] == anchor):
                # the walls that placed the frame failed the gate: their translation too
                step_translations = [t for t in step_translations if t.earlier != anchor]
            self.translation_links += step_translations
            translations = self._solved_translations(solved, p, records)
        result = dataclasses.replace(result, pose={**result.pose, "heading_links": records})
        turns = solved - np.asarray(self.headings)
        turns[np.abs(turns) < _NO_TURN_DEG] = 0.0
        frames = [before for _, before in unremoved] + [result]
        moved = self._moved(frames, turns, translations, frame.file)
        if all(new is old for new, old in zip(moved, frames)):
            return previous, result
        for q, new in enumerate(moved[:-1]):
            if new is not frames[q]:
                unremoved[q] = (unremoved[q][0], new)
        self.headings = [float(r.rotation_deg) for r in moved]
        self.translations = [tuple(float(v) for v in r.translation_m) for r in moved]
        by_file = {new.file: new for q, new in enumerate(moved[:-1]) if new is not frames[q]}

        def refreshed(earlier: PreviousFrame) -> PreviousFrame:
            return dataclasses.replace(earlier, result=by_file.get(earlier.result.file,
                                                                   earlier.result))
        previous = dataclasses.replace(refreshed(previous),
                                       earlier=tuple(refreshed(e) for e in previous.earlier))
        return previous, moved[-1]

    def _solved_translations(self, headings: np.ndarray, p: int, records: list[dict]
                             ) -> np.ndarray:
        """The chain's least-squares translations given the solved ``headings``, with the
        directions the walls of the used links across the chain fix (each gated as the
        headings are); ``records`` gain their entries' ``used``, ``innovation_m``, ``sd_m``."""
        pose = self.params.pose
        current = np.asarray(self.translations, dtype=np.float64)
        solved = solve_translations(headings, current, self.translation_links)
        for record in records:
            fixed = [dict(f) for f in record.get("translation_fixed") or []]
            for entry in fixed:
                link = TranslationLink(p - record["frames_back"], p, tuple(entry["direction"]),
                                       entry["offset_m"], pose.wall_offset_sigma_m, "walls")
                innovation, sd = translation_innovation(headings, solved,
                                                        self.translation_links, link)
                used = record["used"] and abs(innovation) <= pose.link_gate_sigma * sd
                entry.update(used=bool(used), innovation_m=innovation, sd_m=sd)
                if used:
                    self.translation_links.append(link)
                    solved = solve_translations(headings, solved, self.translation_links)
            record["translation_fixed"] = fixed
        return solved

    def _append(self, index: int, frame, result: FrameResult) -> None:
        self.headings.append(float(result.rotation_deg))
        self.translations.append(tuple(float(v) for v in result.translation_m))
        self._readings.append(frame)
        self._indices.append(index)

    def _moved(self, frames: list[FrameResult], turns: np.ndarray,
               translations: np.ndarray | None, closed_by: str) -> list[FrameResult]:
        """The frames turned by ``turns`` about their sensors and put at ``translations``;
        without those, with a chained pose each frame's step from the frame it was placed from
        (the one before, or for ``rotation_from="map_walls"`` the anchor) turns with that
        frame, so the translations follow. A frame neither turned nor moved is returned as it
        is."""
        chained = self.params.pose_source != "odometry"
        out, shifts = [], np.zeros((len(frames), 2))
        for q, result in enumerate(frames):
            old = np.asarray(result.translation_m, dtype=np.float64)
            r = q - _placed_from(result)
            if translations is not None:
                shifts[q] = translations[q] - old
                shifts[q][np.abs(shifts[q]) < _NO_SHIFT_M] = 0.0
            elif chained and q > 0 and (turns[r] or shifts[r].any()):
                step = old - np.asarray(frames[r].translation_m, dtype=np.float64)
                shifts[q] = shifts[r] + (rotation_z(turns[r])[:2, :2] - np.eye(2)) @ step
            if turns[q] or shifts[q].any():
                out.append(moved_in_map(result, float(turns[q]), tuple(old + shifts[q]),
                                        closed_by))
            else:
                out.append(result)
        return out


def _recorded(odometry_noise: dict | None, name: str, default: float) -> float:
    """A capture's recorded per-step odometry error ``name`` when it is a number > 0 (a
    Gaussian per step, :class:`sim.odometry.OdometryNoise`), else ``default``."""
    value = (odometry_noise or {}).get(name)
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0:
        return float(default)
    return float(value)


def _placed_from(result: FrameResult) -> int:
    """How many used frames back the frame a result's translation was chained from is: its
    anchor's for ``rotation_from="map_walls"``, else 1."""
    if result.rotation_from == "map_walls" and (result.pose or {}).get("anchor"):
        return int(result.pose["anchor"]["frames_back"])
    return 1
