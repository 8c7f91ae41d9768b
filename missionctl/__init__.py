"""missionctl: the command-line front end (parse, call the library, print).

``missionctl.main(argv) -> int`` runs it in-process; the console script is ``missionctl``.
"""

from missionctl.cli import main

__all__ = ["main"]
