"""Scoring maps against exact ground truth, the thesis's experiments, and the CLI.

``eval.metrics`` is pure computation; ``eval.score`` reads the folders; ``eval.cli`` sits on top.
"""
