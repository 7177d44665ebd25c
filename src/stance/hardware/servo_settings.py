"""The servo settings a motion was planned with, written to the servos before it plays.

A joint trajectory may say (``# servo_bus: compliance_margin = 1, compliance_slope = 16,
punch = 32``, :mod:`stance.hardware.trajectory_file`) the compliance its goals assume: a
walk's goals carry the compliance feedforward (the error at which each servo gives the
planned torque), which is right only for those settings. RoboPlus motions carry a
compliance per page the same way. :func:`apply` writes them to every servo with torque
still off (RAM: addresses 26..29 and 48, lost at power-off) and reads them back; a servo
that does not take them stops the play before anything moves. Nothing else is written.
"""

from __future__ import annotations

from stance.errors import HardwareError
from stance.hardware import protocol as p
from stance.hardware.bus import Bus
from stance.hardware.servo_map import ServoMap

ADDRESS = {  # setting -> (address, bytes it is written to): CW and CCW alike
    "compliance_margin": (p.FIELDS["cw_compliance_margin"].address, 2),
    "compliance_slope": (p.FIELDS["cw_compliance_slope"].address, 2),
    "punch": (p.FIELDS["punch"].address, 2),
}


def encode(key: str, value: int) -> bytes:
    """The bytes of one setting: margin and slope twice (CW, CCW), the punch a word."""
    if key == "punch":
        return int(value).to_bytes(2, "little")
    return bytes([int(value), int(value)])


def describe(settings: dict[str, int]) -> str:
    return ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in settings.items())


def apply(bus: Bus, smap: ServoMap, settings: dict[str, int]) -> None:
    """Write ``settings`` to every servo (one SYNC_WRITE each), then read each one back."""
    for key, value in settings.items():
        address, _ = ADDRESS[key]
        bus.sync_write(address, {i: encode(key, value) for i in smap.ids})
    for key, value in settings.items():
        address, length = ADDRESS[key]
        for i in smap.ids:
            got = bus.read(i, address, length)
            if got != encode(key, value):
                raise HardwareError(
                    f"{smap.label(i)}: {key.replace('_', ' ')} reads {list(got)} after writing "
                    f"{value} (address {address}); the motion's feedforward assumes it: "
                    "nothing was moved"
                )
