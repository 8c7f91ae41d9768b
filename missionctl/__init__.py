"""missionctl: the command-line front end (parse, call the library, print)."""

__all__: list[str] = []
