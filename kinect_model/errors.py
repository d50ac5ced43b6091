"""The project's exception hierarchy.

It lives in the lowest layer (``kinect_model`` imports nothing of the project) so that every
package can raise these and the CLI can catch them once. A :class:`FloorbenchError` is a user's
mistake or a bad input: the CLI prints its message as one line and exits with code 2.
"""

from __future__ import annotations


class FloorbenchError(Exception):
    """Base of every error caused by bad input (a file, a parameter, a scene)."""


class PlyFormatError(FloorbenchError):
    """A PLY file that cannot be read; the message names the file and what is wrong."""


class SceneError(FloorbenchError):
    """An invalid scene or scene file; the message names the field."""


class CaptureError(FloorbenchError):
    """A capture folder that breaks the contract of DESIGN.md (missing file, bad field)."""


class NoFloorFound(FloorbenchError):
    """No plane in a frame qualifies as the floor."""
