"""MAVLink mission transfer (upload, download, clear, verify) and a loopback autopilot."""

__all__: list[str] = []
