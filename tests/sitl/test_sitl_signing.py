"""MAVLink 2 signing against ArduPilot SITL.

PX4 v1.15 has no MAVLink signing (its mavlink module neither handles SETUP_SIGNING nor checks
signatures), so only ArduPilot is tested. ArduPilot takes the key from SETUP_SIGNING (any link,
while disarmed), signs on every link from then on, and rejects unsigned packets on every
channel but the first (SERIAL0, "assumed to be secure": `accept_unsigned_callback` in
``GCS_Signing.cpp``). So the key is set over SERIAL0 (TCP) and the signed and unsigned uploads
go over SERIAL1 (UDP).
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from mavlink_bridge import (
    LinkError,
    MissionClient,
    SigningConfig,
    SigningError,
    TransferConfig,
    TransferTimeout,
    key_from_passphrase,
)
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.signing import signing_timestamp
from missions import MissionType, read_mission

PLAN = Path(__file__).parents[1] / "data" / "sitl" / "warehouse.plan"


@pytest.mark.sitl("ardupilot")
@pytest.mark.parametrize("firmware", ["ardupilot"])
def test_signed_upload_is_verified_and_unsigned_or_wrongly_signed_links_are_refused(sitl):
    key = key_from_passphrase("jps-mission-planner sitl")
    setup = sitl.link()
    sitl.record(setup, "setup_signing", operations=["SETUP_SIGNING on SERIAL0"])
    target = setup.target
    setup.send(
        mavlink.MAVLink_setup_signing_message(
            target.system, target.component, list(key), signing_timestamp(time.time())
        )
    )
    time.sleep(1.0)  # ArduPilot saves the key and reloads it on every channel at once
    setup.close()
    serial1 = f"udpin:127.0.0.1:{sitl.process.udp_listen_port}"

    signed = sitl.link(serial1, signing=SigningConfig(key=key))
    assert signed.vehicle is not None and signed.vehicle.signed
    sitl.record(signed, "signed_upload", operations=[
        "upload mission+fence+rally, verify", "SERIAL1 (UDP), MAVLink 2 signed"])  # fmt: skip
    plan = read_mission(PLAN)
    result = MissionClient(signed).upload(plan)
    assert result.verified and all(c.ok for c in result.comparisons)
    signed.close()

    with pytest.raises(SigningError):
        sitl.link(serial1, timeout_s=0, signing=SigningConfig(key=bytes(32)))

    # Unsigned: the vehicle's (signed) heartbeats still reach us, but it ignores what we send.
    unsigned = sitl.link(serial1)
    sitl.record(unsigned, "unsigned_ignored", operations=["clear all, unsigned, after signing"])
    short = TransferConfig(timeout_s=0.5, max_retries=2)
    with pytest.raises((TransferTimeout, LinkError)):
        MissionClient(unsigned, config=short).clear(MissionType.ALL)
    unsigned.close()

    # The signed mission is still there: the unsigned clear was not obeyed.
    again = sitl.link(serial1, signing=SigningConfig(key=key))
    held = MissionClient(again).download(MissionType.MISSION).mission
    assert len(held.items) == len(plan.for_upload("ardupilot").items)
