"""Upload and download through a lossy link, in-process on a fake clock: the loss sweep in CPU
seconds.

The sans-I/O `UploadTransfer` / `DownloadTransfer` (the ones `upload_items`, `download_items`
and every readback use) talk to the loopback's mission server directly
(`mavlink_bridge.loopback.inprocess.run_in_process`): each message packed and parsed as bytes,
each direction dropping datagrams with the given probability (seeded), delivered 10 ms later.
Simulated time jumps to the next event, so what takes minutes of waiting over real sockets
(`bench/loss_sweep.py`) takes seconds of CPU here.

    python bench/loss_sweep_inprocess.py                 # 0-40 % loss, 50 seeds, 100 items
    python bench/loss_sweep_inprocess.py --seeds 10 --items 50

Prints one Markdown row per (firmware, loss); writes nothing.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

from mavlink_bridge._transfer_upload import UploadTransfer  # noqa: E402
from mavlink_bridge.errors import BridgeError  # noqa: E402
from mavlink_bridge.loopback.inprocess import (  # noqa: E402
    FakeClock,
    in_process_server,
    run_in_process,
)
from mavlink_bridge.transfer import Target  # noqa: E402
from mavlink_bridge.transfers import DownloadTransfer  # noqa: E402
from missions.items import MissionItem  # noqa: E402


def _items(n: int) -> tuple[MissionItem, ...]:
    return tuple(MissionItem(seq=i, frame=6, command=16, param4=math.nan,
                             x=473977420 + 10 * i, y=85455940, z=10.0) for i in range(n))


def sweep(profile: str, operation: str, loss: float, seeds: int, n: int) -> dict:
    complete, retries, simulated, failures = 0, [], [], Counter()
    cpu = time.process_time()
    for seed in range(seeds):
        items = _items(n)
        server, store, outbox = in_process_server(
            profile, {0: items} if operation == "download" else None)
        transfer = (DownloadTransfer(target=Target(system=1)) if operation == "download" else
                    UploadTransfer(target=Target(system=1), items=items, firmware=profile))
        clock = FakeClock()
        try:
            result = run_in_process(transfer, server, outbox, clock=clock, loss=loss, seed=seed)
        except BridgeError as exc:  # a typed failure (timeout, lost final ACK), never wrong data
            simulated.append(clock.now)
            failures[type(exc).__name__] += 1
            continue
        got = result.items if operation == "download" else store.stored(0)
        if [i.x for i in got] != [i.x for i in items]:
            raise SystemExit(f"{profile} {operation} loss {loss} seed {seed}: wrong items")
        complete += 1
        retries.append(result.retries)
        simulated.append(clock.now)
    return {"complete": complete, "retries": statistics.median(retries) if retries else None,
            "simulated_s": sum(simulated), "cpu_s": time.process_time() - cpu,
            "failures": ", ".join(f"{n} {name}" for name, n in sorted(failures.items())) or "-"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--items", type=int, default=100)
    args = parser.parse_args(argv)
    print(f"| firmware | transfer | loss each way | complete of {args.seeds} | failures | "
          "median retries | simulated s | CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    for profile in ("px4", "ardupilot"):
        for operation in ("upload", "download"):
            for loss in (0.0, 0.1, 0.2, 0.3, 0.4):
                r = sweep(profile, operation, loss, args.seeds, args.items)
                print(f"| {profile} | {operation} | {loss:.0%} | {r['complete']} | "
                      f"{r['failures']} | {r['retries']} | {r['simulated_s']:.0f} | "
                      f"{r['cpu_s']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
