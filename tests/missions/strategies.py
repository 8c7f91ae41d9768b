"""Hypothesis strategies for random missions that every format can carry exactly."""

from __future__ import annotations

from hypothesis import strategies as st

from missions import HomePosition, Mission, MissionItem, MissionType

GLOBAL = (0, 3, 5, 6, 10)
OTHER = (1, 2, 4, 7, 8, 21)
_params = st.one_of(
    st.just(float("nan")),
    st.floats(allow_nan=False, allow_infinity=False, width=32),
    st.floats(min_value=-1e6, max_value=1e6, allow_nan=False),
)
_finite = st.floats(min_value=-1e5, max_value=1e5, allow_nan=False)
_lat_e7 = st.integers(-900_000_000, 900_000_000)
_lon_e7 = st.integers(-1_800_000_000, 1_800_000_000)
_int32 = st.integers(-(2**31), 2**31 - 1)


@st.composite
def mission_items(draw, max_size: int = 12) -> list[MissionItem]:
    count = draw(st.integers(0, max_size))
    items = []
    for seq in range(count):
        frame = draw(st.sampled_from(GLOBAL + OTHER))
        if frame in GLOBAL:
            x, y = draw(_lat_e7), draw(_lon_e7)
        else:
            x, y = draw(_int32), draw(_int32)
        items.append(
            MissionItem(
                seq=seq,
                frame=frame,
                # Known and unknown commands alike (31000+ are user-defined in MAVLink).
                command=draw(
                    st.one_of(
                        st.sampled_from([16, 17, 20, 21, 22, 178, 183, 206]), st.integers(0, 65535)
                    )
                ),
                current=int(seq == 0),
                autocontinue=draw(st.integers(0, 1)),
                param1=draw(_params),
                param2=draw(_params),
                param3=draw(_params),
                param4=draw(_params),
                x=x,
                y=y,
                z=draw(_finite),
            )
        )
    return items


@st.composite
def fences(draw) -> list[MissionItem]:
    items: list[MissionItem] = []
    for _ in range(draw(st.integers(0, 3))):
        count = draw(st.integers(3, 6))
        command = draw(st.sampled_from([5001, 5002]))
        for _ in range(count):
            items.append(
                MissionItem(
                    seq=len(items),
                    frame=0,
                    command=command,
                    param1=float(count),
                    x=draw(_lat_e7),
                    y=draw(_lon_e7),
                    mission_type=MissionType.FENCE,
                )
            )
    for _ in range(draw(st.integers(0, 2))):
        items.append(
            MissionItem(
                seq=len(items),
                frame=0,
                command=draw(st.sampled_from([5003, 5004])),
                param1=draw(st.floats(min_value=0.5, max_value=5e4)),
                x=draw(_lat_e7),
                y=draw(_lon_e7),
                mission_type=MissionType.FENCE,
            )
        )
    return items


@st.composite
def missions(draw, firmware: str | None = None) -> Mission:
    firmware = firmware or draw(st.sampled_from(["px4", "ardupilot"]))
    home = HomePosition(
        lat_deg=draw(_lat_e7.filter(lambda v: v != 0)) / 1e7,
        lon_deg=draw(_lon_e7) / 1e7,
        alt_amsl_m=draw(_finite),
    )
    rally = [
        MissionItem(
            seq=i,
            frame=3,
            command=5100,
            x=draw(_lat_e7),
            y=draw(_lon_e7),
            z=draw(_finite),
            mission_type=MissionType.RALLY,
        )
        for i in range(draw(st.integers(0, 2)))
    ]
    px4 = Mission(
        items=tuple(draw(mission_items())),
        fence=tuple(draw(fences())),
        rally=tuple(rally),
        firmware="px4",
        planned_home=home,
        vehicle_type=draw(st.integers(0, 255)),
        cruise_speed_m_s=draw(st.floats(min_value=0.1, max_value=100)),
        hover_speed_m_s=draw(st.floats(min_value=0.1, max_value=100)),
        notes=tuple(draw(st.lists(st.text(max_size=30), max_size=3))),
    )
    return px4.for_firmware(firmware)
