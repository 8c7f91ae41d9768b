"""``python -m mavlink_bridge.loopback``: run one loopback autopilot until SIGINT / SIGTERM."""

from mavlink_bridge.loopback.autopilot import main

raise SystemExit(main())
