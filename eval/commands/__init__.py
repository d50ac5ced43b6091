"""One module per ``floorbench`` sub-command, each with ``add_parser(sub)`` and ``run(args)``.

``eval.cli`` finds them here; ``common`` holds what they share.
"""
