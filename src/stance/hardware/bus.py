"""The servo bus: Dynamixel Protocol 1.0 on ``dynamixel-sdk``.

AX servos have no SYNC_READ or BULK_READ, so reading is one READ per servo;
writing goals to every servo is one SYNC_WRITE (no reply). The SDK's packet
code is used unchanged; only its :class:`PortHandler` is subclassed to set the
reply timeout from what the bus really needs instead of the SDK's fixed
``2 * LATENCY_TIMER + 2`` ms (34 ms for a missing servo), and to time it on the
monotonic clock:

    timeout = (instruction + reply bytes) * 10 / baud + return delay + latency + margin

``latency`` is the USB adapter's latency timer (read from sysfs on Linux; 16 ms
assumed when unknown), ``margin`` is ``USB_MARGIN`` on a real adapter and
``PTY_MARGIN`` on a pseudo-terminal (an emulator on a loaded virtual machine
was seen to answer up to ~30 ms late). The SDK waits for a reply by spinning
on a non-blocking read, which costs a CPU core; by default the port here
sleeps in ``select`` until the bytes come instead (``spin=True`` restores the
SDK's way). The SDK is not thread-safe: use one :class:`Bus` from one thread.
"""

from __future__ import annotations

import fcntl
import os
import re
import select
import stat
import termios
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from dynamixel_sdk import PacketHandler, PortHandler  # type: ignore[import-untyped]
from dynamixel_sdk import robotis_def as rd

from stance.errors import HardwareError, PortError
from stance.hardware import protocol as p
from stance.hardware.port_lock import PortBusy, PortGone, lock_port, port_users, strerror

USB_MARGIN = 0.002  # [s] reply timeout margin on a USB adapter
PTY_MARGIN = 0.050  # [s] on a pseudo-terminal (emulator; VM scheduling)
UNKNOWN_LATENCY = 0.016  # [s] the FTDI default, assumed when it cannot be read
MAX_PACKET = 250  # [bytes] the SDK's limit for one packet


class ServoFault(HardwareError):
    """One servo failed: it did not answer, its answer was corrupt, or it reported an error."""

    def __init__(self, servo_id: int, kind: str, message: str, error: int = 0):
        super().__init__(message)
        self.servo_id = servo_id
        self.kind = kind  # "silent", "corrupt", "error"
        self.error = error  # status error bits, for kind "error"


def check_port_path(path: str) -> None:
    """A port that does not exist, or is not a character device, is bad input (exit 2)."""
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        raise PortError(
            f"port {path}: no such device (is the USB adapter plugged in? "
            "see ls /dev/ttyUSB* /dev/serial/by-id/)"
        ) from None
    except OSError as exc:
        raise PortError(f"port {path}: cannot look at it ({exc.strerror})") from None
    if not stat.S_ISCHR(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "not a character device"
        raise PortError(
            f"port {path}: {kind}, not a serial port (valid: a device such as /dev/ttyUSB0)"
        )


@dataclass(frozen=True)
class PortInfo:
    """What kind of serial port a path is."""

    path: str
    device: str  # resolved path
    kind: str  # "usb-serial", "pty" or "other"
    latency: float | None  # [s] the adapter's latency timer, when known
    latency_file: str | None


def port_info(path: str, sysfs: str | Path = "/sys/bus/usb-serial/devices") -> PortInfo:
    """Resolve ``path`` (symlinks such as /dev/serial/by-id/...) and read its latency timer."""
    device = os.path.realpath(path)
    name = os.path.basename(device)
    if device.startswith("/dev/pts/"):
        return PortInfo(path, device, "pty", 0.0, None)
    if re.fullmatch(r"ttyUSB\d+", name):
        f = Path(sysfs) / name / "latency_timer"
        try:
            latency = int(f.read_text().strip()) / 1000.0
        except (OSError, ValueError):
            latency = None
        return PortInfo(path, device, "usb-serial", latency, str(f))
    return PortInfo(path, device, "other", None, None)


def latency_warning(info: PortInfo) -> str | None:
    """A warning when the adapter's latency timer is above 1 ms, saying how to lower it."""
    if info.kind != "usb-serial" or info.latency is None or info.latency <= 0.001:
        return None
    name = os.path.basename(info.device)
    return (
        f"warning: {info.path}: the USB adapter's latency timer is {info.latency * 1e3:.0f} ms "
        f"(> 1 ms), so every servo reply can wait that long; lower it with "
        f"'echo 1 | sudo tee {info.latency_file}' (until unplugged) or a udev rule: "
        f'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", '
        f'KERNEL=="{name}", ATTR{{latency_timer}}="1"'
    )


class _Port(PortHandler):  # type: ignore[misc]
    """The SDK's port with a reply timeout that fits the bus, on the monotonic clock.

    With ``block``, waiting for reply bytes sleeps in ``select`` (woken by the
    bytes) instead of spinning on a non-blocking read: no CPU core burnt, and
    on a loaded machine the process that must answer (an emulator) gets the CPU.
    """

    wait_ms = 34.0  # fixed part of the reply timeout [ms]; set by Bus
    block = True

    rx_seen = b""  # the bytes received since the last request (to name a wrong-ID reply)

    def readPort(self, length: int) -> bytes:  # noqa: N802
        data: bytes = self.ser.read(length)
        if not data and self.block:
            left = (self.packet_timeout - self.getTimeSinceStart()) / 1000.0  # [s]
            if left > 0:
                select.select([self.ser.fileno()], [], [], left)
            data = self.ser.read(length)
        self.rx_seen = (self.rx_seen + data)[-256:]
        return data

    def getCurrentTime(self) -> float:  # noqa: N802  (SDK name) [ms]
        return time.monotonic() * 1000.0

    def setPacketTimeout(self, packet_length: int) -> None:  # noqa: N802
        # packet_length: bytes of the expected reply; + 8 for the instruction itself
        self.packet_start_time = self.getCurrentTime()
        self.rx_seen = b""
        self.packet_timeout = self.tx_time_per_byte * (packet_length + 8) + self.wait_ms


@dataclass(frozen=True)
class ServoInfo:
    """What ``scan`` learns about one servo."""

    id: int
    model: int
    position: int  # [tick]
    voltage: float  # [V]
    temperature: int  # [deg C]
    return_delay: float  # [s]
    error: int  # status error bits


class Bus:
    """A Protocol 1.0 bus of AX servos behind one serial port."""

    def __init__(
        self,
        port: str,
        baudrate: int = 1_000_000,
        *,
        names: Mapping[int, str] | None = None,
        return_delay: float = 250 * p.RETURN_DELAY_UNIT,
        reply_timeout: float | None = None,
        spin: bool = False,
    ):
        self.path = port
        self.baudrate = baudrate
        self.names = dict(names or {})
        self.info = port_info(port)
        self.return_delay = return_delay  # [s] the slowest servo's Return Delay Time
        self.fixed_timeout = reply_timeout  # [s] override of the computed wait
        self.spin = spin  # wait for replies by spinning (the SDK's way) instead of select
        self.port: _Port | None = None
        self.ph = PacketHandler(1.0)
        self.warnings: list[str] = []

    # ------------------------------------------------------------------ port
    def open(self) -> Bus:
        """Open the port.

        A path that does not exist or is not a serial device is bad input
        (:class:`PortError`, exit 2); a port that exists but cannot be opened
        (busy, permissions, I/O) is a failed run (:class:`HardwareError`).
        """
        if self.port is not None:  # open already (``with session.open_bus(...)``)
            return self
        check_port_path(self.path)
        if self.baudrate not in p.SDK_BAUDRATES:
            raise PortError(
                f"--baudrate {self.baudrate}: not one the SDK can set (valid: "
                f"{', '.join(str(b) for b in p.SDK_BAUDRATES)}; the AX default is 1000000)"
            )
        port = _Port(self.path)
        port.baudrate = self.baudrate
        port.block = not self.spin
        try:
            ok = port.openPort()
        except Exception as exc:  # serial.SerialException, OSError
            if getattr(exc, "errno", None) == 16:  # EBUSY: another program set TIOCEXCL
                raise PortBusy(
                    f"port {self.path}: in use by another program "
                    f"({port_users(self.info.device)}); one program drives a bus at a time"
                ) from None
            raise HardwareError(f"port {self.path}: cannot open it ({exc})") from None
        if not ok:
            raise HardwareError(f"port {self.path}: could not set {self.baudrate} bit/s")
        lock_port(port, self.path, self.info.device)
        self.port = port
        self._set_wait()
        warning = latency_warning(self.info)
        if warning:
            self.warnings.append(warning)
        return self

    def close(self) -> None:
        if self.port is not None and self.port.is_open:
            try:
                fcntl.ioctl(self.port.ser.fileno(), termios.TIOCNXCL)
            except (OSError, ValueError):
                pass
            try:
                self.port.closePort()
            except (OSError, termios.error):  # the device is gone already
                pass
        self.port = None

    def __enter__(self) -> Bus:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def reply_wait(self) -> float:
        """Fixed part of the reply timeout [s]: return delay + adapter latency + margin."""
        if self.fixed_timeout is not None:
            return self.fixed_timeout
        if self.info.kind == "pty":
            return self.return_delay + PTY_MARGIN
        latency = self.info.latency if self.info.latency is not None else UNKNOWN_LATENCY
        return self.return_delay + latency + USB_MARGIN

    def set_return_delay_assumed(self, delay: float) -> None:
        """Tell the bus the slowest servo's Return Delay Time [s] (recomputes the timeout)."""
        self.return_delay = delay
        self._set_wait()

    def _set_wait(self) -> None:
        if self.port is not None:
            self.port.wait_ms = self.reply_wait * 1000.0

    def _require(self) -> _Port:
        if self.port is None:
            raise HardwareError(f"port {self.path}: not open")
        return self.port

    def label(self, servo_id: int) -> str:
        name = self.names.get(servo_id)
        return f"servo ID {servo_id}" + (f" ({name})" if name else "")

    # ------------------------------------------------------------------ transactions
    def _comm(self, servo_id: int, result: int, what: str) -> None:
        if result == rd.COMM_SUCCESS:
            return
        other = self._other_id(servo_id) if result == rd.COMM_RX_TIMEOUT else None
        if other is not None:
            raise ServoFault(
                servo_id,
                "wrong_id",
                f"{self.label(servo_id)} did not answer {what}: a status packet from ID "
                f"{other} came instead (two servos with one ID, or an ID that was changed)",
            )
        if result == rd.COMM_RX_TIMEOUT:
            raise ServoFault(
                servo_id,
                "silent",
                f"{self.label(servo_id)} did not answer {what} within "
                f"{self.reply_wait * 1e3:.1f} ms (no status packet)",
            )
        if result == rd.COMM_RX_CORRUPT:
            raise ServoFault(
                servo_id,
                "corrupt",
                f"{self.label(servo_id)} sent a corrupted status packet to {what} "
                "(bad checksum or truncated)",
            )
        raise HardwareError(f"port {self.path}: {what} failed ({self.ph.getTxRxResult(result)})")

    def _other_id(self, servo_id: int) -> int | None:
        """The ID of a status packet from another servo among the bytes of the last reply."""
        seen = self.port.rx_seen if self.port is not None else b""
        for k in range(len(seen) - 5):
            if seen[k] == seen[k + 1] == 0xFF and seen[k + 2] not in (0xFF, servo_id):
                body = seen[k + 2 : k + 4 + seen[k + 3]]
                if len(body) == seen[k + 3] + 2 and p.checksum(body[:-1]) == body[-1]:
                    return int(seen[k + 2])
        return None

    def check_status(self, servo_id: int, error: int, what: str) -> None:
        if error:
            raise ServoFault(
                servo_id,
                "error",
                f"{self.label(servo_id)} reports {p.describe_error(error)} in its answer to {what}",
                error,
            )

    def _io(self, fn, *args):  # type: ignore[no-untyped-def]
        port = self._require()
        try:
            return fn(port, *args)
        except (OSError, ValueError, termios.error) as exc:
            # serial.SerialException is an OSError; a tty whose adapter vanished fails
            # tcflush with termios.error (EIO), which is not one
            raise PortGone(
                f"port {self.path}: the serial device failed ({strerror(exc)}): "
                "the USB adapter was unplugged or lost power"
            ) from None
        finally:
            port.is_using = False  # an exception mid-packet must not leave the port "busy"

    def read_raw(self, servo_id: int, address: int, length: int) -> tuple[bytes, int]:
        """One READ: (data, status error bits). Raises ServoFault if no valid answer."""
        what = f"READ {address}+{length}"
        data, result, error = self._io(self.ph.readTxRx, servo_id, address, length)
        self._comm(servo_id, result, what)
        if len(data) != length:
            self.check_status(servo_id, error or p.ERR_RANGE, what)
        return bytes(data), error

    def read(self, servo_id: int, address: int, length: int) -> bytes:
        """One READ; any error bit in the answer raises ServoFault."""
        data, error = self.read_raw(servo_id, address, length)
        self.check_status(servo_id, error, f"READ {address}+{length}")
        return data

    def read_table(self, servo_id: int) -> tuple[bytes, int]:
        """The whole control table (0..49) in one READ: (50 bytes, status error bits)."""
        return self.read_raw(servo_id, 0, p.TABLE_SIZE)

    def read_word(self, servo_id: int, address: int) -> int:
        return int.from_bytes(self.read(servo_id, address, 2), "little")

    def write(self, servo_id: int, address: int, data: bytes) -> None:
        """One WRITE with status reply; an error bit raises ServoFault."""
        what = f"WRITE {address}+{len(data)}"
        result, error = self._io(self.ph.writeTxRx, servo_id, address, len(data), list(data))
        self._comm(servo_id, result, what)
        self.check_status(servo_id, error, what)

    def ping(self, servo_id: int) -> int | None:
        """PING (then READ of the model number); ``None`` when nobody answers."""
        model, result, _ = self._io(self.ph.ping, servo_id)
        if result == rd.COMM_RX_TIMEOUT:
            return None
        self._comm(servo_id, result, "PING")
        return int(model)

    def broadcast_write(self, address: int, data: bytes) -> None:
        """WRITE to every servo on the bus (ID 254; nobody answers)."""
        result = self._io(self.ph.writeTxOnly, p.BROADCAST_ID, address, len(data), list(data))
        if result != rd.COMM_SUCCESS:
            raise HardwareError(
                f"port {self.path}: broadcast WRITE failed ({self.ph.getTxRxResult(result)})"
            )

    def sync_write(self, address: int, data: Mapping[int, bytes]) -> None:
        """One SYNC_WRITE of equal-length ``data`` per ID (split if over 250 bytes)."""
        if not data:
            return
        length = len(next(iter(data.values())))
        if any(len(d) != length for d in data.values()):
            raise ValueError("sync_write: every servo needs the same number of bytes")
        per_packet = (MAX_PACKET - 8) // (1 + length)
        items = list(data.items())
        for k in range(0, len(items), per_packet):
            param: list[int] = []
            for servo_id, d in items[k : k + per_packet]:
                param.append(servo_id)
                param.extend(d)
            result = self._io(self.ph.syncWriteTxOnly, address, length, param, len(param))
            if result != rd.COMM_SUCCESS:
                raise HardwareError(
                    f"port {self.path}: SYNC_WRITE failed ({self.ph.getTxRxResult(result)})"
                )

    # ------------------------------------------------------------------ servo operations
    def read_positions(self, ids: Iterable[int]) -> dict[int, int]:
        """Present Position of each servo [tick], one READ each."""
        return {i: self.read_word(i, p.ADDR_PRESENT) for i in ids}

    def write_goals(
        self, goals: Mapping[int, int], speeds: Mapping[int, int] | None = None
    ) -> None:
        """Goal Position [tick] (and Moving Speed [units]) of every servo in one SYNC_WRITE."""
        if speeds is None:
            data = {i: int(g).to_bytes(2, "little") for i, g in goals.items()}
            self.sync_write(p.ADDR_GOAL, data)
            return
        data = {
            i: int(g).to_bytes(2, "little") + int(speeds[i]).to_bytes(2, "little")
            for i, g in goals.items()
        }
        self.sync_write(p.ADDR_GOAL, data)

    def write_speeds(self, speeds: Mapping[int, int]) -> None:
        """Moving Speed [units] of each servo in one SYNC_WRITE (no goal is touched)."""
        self.sync_write(p.ADDR_SPEED, {i: int(v).to_bytes(2, "little") for i, v in speeds.items()})

    def set_torque(self, ids: Iterable[int], on: bool) -> None:
        """Torque Enable on every servo (one SYNC_WRITE), then read it back from each."""
        ids = list(ids)
        self.sync_write(p.ADDR_TORQUE_ENABLE, {i: bytes([1 if on else 0]) for i in ids})
        for i in ids:
            value = self.read(i, p.ADDR_TORQUE_ENABLE, 1)[0]
            if value != (1 if on else 0):
                raise ServoFault(
                    i, "error", f"{self.label(i)} did not take Torque Enable = {int(on)}"
                )

    def set_return_delay(self, ids: Iterable[int], delay: float) -> None:
        """Return Delay Time of each servo [s], in 2 us steps (0 .. 508 us)."""
        value = int(round(delay / p.RETURN_DELAY_UNIT))
        if not 0 <= value <= 254:
            raise HardwareError(f"return delay {delay * 1e6:.0f} us: valid 0 .. 508 us")
        for i in ids:
            self.write(i, p.ADDR_RETURN_DELAY, bytes([value]))
        self.set_return_delay_assumed(value * p.RETURN_DELAY_UNIT)

    def read_return_delay(self, servo_id: int) -> float:
        """[s]"""
        return self.read(servo_id, p.ADDR_RETURN_DELAY, 1)[0] * p.RETURN_DELAY_UNIT

    def servo_info(self, servo_id: int) -> ServoInfo:
        """Model, position, voltage, temperature and return delay of one servo (2 READs)."""
        head, e1 = self.read_raw(servo_id, p.ADDR_MODEL, p.ADDR_RETURN_DELAY + 1)
        block, e2 = self.read_raw(servo_id, p.ADDR_PRESENT, p.ADDR_TEMPERATURE - p.ADDR_PRESENT + 1)
        return ServoInfo(
            id=servo_id,
            model=int.from_bytes(head[0:2], "little"),
            position=int.from_bytes(block[0:2], "little"),
            voltage=block[p.ADDR_VOLTAGE - p.ADDR_PRESENT] / 10.0,
            temperature=block[p.ADDR_TEMPERATURE - p.ADDR_PRESENT],
            return_delay=head[p.ADDR_RETURN_DELAY] * p.RETURN_DELAY_UNIT,
            error=e1 | e2,
        )

    def scan(self, ids: Iterable[int], quick: float | None = None) -> list[int]:
        """IDs that answer a PING. With ``quick`` [s], unanswered IDs wait only that long."""
        port = self._require()
        found = []
        saved = port.wait_ms
        if quick is not None:
            port.wait_ms = min(saved, quick * 1000.0)
        try:
            for i in ids:
                if self.ping(i) is not None:
                    found.append(i)
        finally:
            port.wait_ms = saved
        return found
