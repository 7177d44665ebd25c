"""The physics twin of the bus (``stance robot emulate --physics``): emulated AX-12As whose
horns are the joints of the robot simulated in MuJoCo, standing on the floor, able to fall.

The bus is :class:`~stance.hardware.emulator.AxBusModel` unchanged (packets, byte timing,
faults, alarms, heat); only the horn's motion differs: instead of moving toward the goal
at the Moving Speed, each servo drives its joint in the scene of our MuJoCo engine
(:class:`stance.engines.mujoco.MujocoEngine`, i.e. ``build_scene``: the robot with its
servos' gearbox and back-EMF, :func:`stance.servo.servo_description`, the gearbox's
Coulomb friction as MuJoCo ``frictionloss``), with the torque of the compliance law of
:mod:`stance.servo`, evaluated every step ``dt`` of the scenario as our engine loop does:

* set-point: :func:`~stance.servo.advance_setpoint` toward the Goal Position at the
  Moving Speed the host wrote (0: no speed control); with torque off it follows the horn,
  so a servo switched on starts from where it is;
* drive: :func:`~stance.servo.drive_torque` of :func:`~stance.servo.error_ticks`, with
  :class:`~stance.servo.ServoParams` made by ``ServoParams.from_bus`` from the robot
  file's ``[servo_bus]`` and the servo's own control table (CW / CCW Compliance Margin
  and Slope by the error's direction, Punch, Torque Limit);
* Torque Enable 0, Torque Limit 0 (an alarm's shutdown), a ``limp`` fault, wheel mode:
  no drive, and no back-EMF braking either (*twin choice*: the H-bridge is off, the
  motor coasts; with torque on it always conducts, as :mod:`stance.servo` assumes);
* Present Position (whole ticks), Present Speed and Present Load (the drive's duty,
  direction bit 10 = CW) come from the simulation. Not modelled here: the ``block``,
  ``stuck`` and ``load`` faults (they act on the kinematic horn only).

Time: lockstep with the bus clock. Before each packet is handled, and whenever the
server wakes (every :data:`IDLE_WAKE`), the simulation is stepped to that instant of
``time.monotonic()`` (its time is the bus time since the twin started), so a READ
answers the state at the packet's arrival and a write acts from then on. One catch-up
computes at most :data:`MAX_CATCHUP` of wall time; a simulation that cannot keep up lags
instead, and the lag is measured and reported (``summary.json`` ``twin``).

Power-up (*twin choice*): the robot stands on the floor in the start posture (a
``--start-pose`` file's first row, else the scenario's initial posture), settled on
MuJoCo's soft contacts, and every servo holds that pose with torque on, as if it had been
brought there (a real AX-12A powers up with torque off: the robot would be held by hand).
The run folder it writes at the end: :mod:`stance.hardware.twin_log`.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin

from stance import servo
from stance.engines.mujoco import MujocoEngine, floor_wrenches, state
from stance.hardware import protocol as p
from stance.hardware.emulated_servo import EmulatedServo, Motion
from stance.hardware.emulator import AxBusModel
from stance.hardware.servo_map import ServoMap
from stance.model.posture import reference_posture
from stance.run.setup import Setup, make_setup, project_to_floor
from stance.scenario import Scenario

IDLE_WAKE = 0.002  # [s] the server wakes this often to keep the simulation at the bus time
PACKET_BUDGET = 0.001  # [s] of computing at most before a packet is handled (its reply waits;
# none while the simulation lags: the packet is answered from the state simulated so far)
IDLE_BUDGET = 0.001  # [s] of computing at most between two looks at the port
LAGGING = 0.005  # [s] a catch-up that leaves the simulation further behind is counted
MAX_ROWS = 240_000  # log rows kept (20 min at a row every 5 ms, about 200 MB)
WRITES = ("WRITE", "SYNC_WRITE", "ACTION", "RESET", "REG_WRITE")


class TwinServo(EmulatedServo):
    """An emulated AX-12A whose horn the twin moves (Present Speed and Load words too)."""

    def __init__(self, servo_id: int, position: int, motion: Motion, now: float = 0.0):
        self.speed_word = 0
        self.load_word = 0
        super().__init__(servo_id, position, motion, now)
        self.set("torque_enable", 1)  # twin choice: powered up holding the start pose

    def _move(self, dt: float) -> tuple[int, int]:
        return self.speed_word, self.load_word if self.driving() else 0


def twin_setup(
    s: Scenario, start: np.ndarray | None, xy: tuple[float, float] = (0.0, 0.0), what: str = ""
) -> Setup:
    """The scenario's setup in MuJoCo on servos; with ``start`` (joint angles (n,), the
    robot file's order), the robot in that posture, its soles flat on the floor, the base
    at ``xy`` [m]; ``what``: where the posture comes from (the summary's)."""
    s = s.with_overrides(engine="mujoco", actuation="servo")
    setup = make_setup(s)
    if start is None:
        return setup
    robot = setup.robot
    q = robot.neutral()
    q[7:] = start
    q = reference_posture(robot, q, s.floor_z)
    q[:2] = xy
    q, _ = project_to_floor(robot, q, setup.feet, s.floor_z)
    return replace(setup, q0=q, posture=what or "the first row of --start-pose")


class Twin:
    """The simulated robot and the servos' drive (see the module docstring)."""

    def __init__(self, setup: Setup, smap: ServoMap, now: float, log_every: int = 5,
                 supply_voltage: float | None = None):  # fmt: skip
        self.setup, self.smap = setup, smap
        s, robot = setup.scenario, setup.robot
        self.robot, self.desc = robot, robot.description
        self.engine = MujocoEngine.from_setup(setup)
        self.settle = self.engine.settle()
        self.m, self.d = self.engine.model, self.engine.data
        self.dt, self.substeps, self.log_every = s.dt, s.mj_substeps, log_every
        names = robot.joint_names
        self.col = np.array([names.index(c.joint) for c in smap.channels])  # joint per servo
        jid = [self.m.joint(c.joint).id for c in smap.channels]
        self.qadr = np.array([self.m.jnt_qposadr[j] for j in jid])
        self.dadr = np.array([self.m.jnt_dofadr[j] for j in jid])
        self.sign = np.array([c.sign for c in smap.channels], dtype=float)
        self.zero = np.array([c.zero for c in smap.channels], dtype=float)
        servo.params_of(self.desc)  # a robot without [servo_bus]: its one clear line
        bus = self.desc.servo_bus
        assert bus is not None
        if supply_voltage is not None:  # --supply-voltage: the stall torque and speed at it
            bus = replace(bus, supply_voltage=supply_voltage)
        self.servo_bus = bus
        self.params = servo.ServoParams.from_bus(bus)
        self.res = self.params.resolution
        unit = servo.ServoParams.from_bus(replace(self.servo_bus, moving_speed=1))
        self.speed_unit = unit.moving_speed  # [rad/s] one unit of Moving Speed
        emf = servo.emf_damping(self.params, setup.joint_damping)[self.col]
        self.damping_on = self.m.dof_damping[self.dadr].copy()  # D + K_emf (servo_robot)
        self.damping_off = self.damping_on - emf
        self.kemf = emf
        n = len(smap.channels)
        self.q0 = setup.q0[7:][self.col].copy()
        self.setpoint = self.q0.copy()
        self.goal = self.q0.copy()
        self.speed = np.full(n, math.inf)  # [rad/s] each servo's Moving Speed (inf: 0)
        self.on = np.ones(n)
        self._params: dict[tuple[int, ...], servo.ServoParams] = {}
        b = self.servo_bus  # until a table is read: the robot file's settings, torque on
        law = self._servo_params(b.torque_limit, b.compliance_margin, b.compliance_slope, b.punch)
        self.groups = [(np.arange(n), law, law)]  # (servos, CCW law, CW law)
        self.drive = np.zeros(n)  # [N m] in the servos' tick direction
        self.backlash = servo.Backlash(n, self.params)  # the gears' play, by drive reversal
        self.t0, self.k = now, 0  # the bus time of step 0, steps taken
        self.busy = 0.0  # [s] wall time spent stepping
        self.lag_max = self.lag_sum = 0.0
        self.lag_n = self.lag_late = 0
        self.first_write: float | None = None  # [s] simulation time of the first goal write
        self.rows: dict[str, list[Any]] = {k: [] for k in ("t", "q", "v", "tau", "W", "goal")}
        self.rows |= {"sat": [], "other": []}
        self.good = (self.d.qpos.copy(), self.d.qvel.copy())  # MuJoCo's state at the last row
        self.touch_other: float | None = None  # [s] first time a part but a sole touched
        self.pending: list[tuple[float, Any]] = []  # (simulation time, command) not yet acting
        self.behind = False  # the last catch-up ran out of its budget
        self.lag_end = 0.0  # [s] the lag when the run ended (then caught up)
        self.failure: str | None = None  # the simulation diverged (it then stands still)
        self.pushes: list[tuple[float, float, np.ndarray]] = []  # (start, end) [s], force [N]
        self.after_goal: list[tuple[float, float, np.ndarray]] = []  # --push: T, duration, F
        self._record()
        self.t0 = max(now, time.monotonic())  # built and settled: the bus time of step 0

    @property
    def t(self) -> float:
        """[s] simulation time."""
        return self.k * self.dt

    # ------------------------------------------------------------------ commands
    def _servo_params(self, torque_limit: int, margin: int, slope: int, punch: int):
        key = (torque_limit, margin, slope, punch)
        hit = self._params.get(key)
        if hit is None:
            bus = replace(self.servo_bus, torque_limit=torque_limit, compliance_margin=margin,
                          compliance_slope=slope, punch=punch)  # fmt: skip
            hit = self._params[key] = servo.ServoParams.from_bus(bus)
        return hit

    def command(self, servos: list[EmulatedServo], now: float) -> None:
        """What the host has written into the servos' tables (goal, speed, torque, law),
        acting from the bus time ``now`` [s] on (at once, or when a lagging simulation
        reaches it)."""
        n = len(servos)
        goal, speed, on = np.empty(n), np.empty(n), np.empty(n)
        groups: dict[tuple[servo.ServoParams, servo.ServoParams], list[int]] = {}
        for i, s in enumerate(servos):
            goal[i] = self.sign[i] * (s.get("goal_position") - self.zero[i]) * self.res
            units = s.get("moving_speed") & 0x3FF
            speed[i] = units * self.speed_unit if units else math.inf  # 0: no speed control
            on[i] = 1.0 if s.driving() and not s.wheel_mode() else 0.0
            tl, punch = s.get("torque_limit"), s.get("punch")
            ccw = self._servo_params(
                tl, s.get("ccw_compliance_margin"), s.get("ccw_compliance_slope"), punch
            )
            cw = self._servo_params(
                tl, s.get("cw_compliance_margin"), s.get("cw_compliance_slope"), punch
            )
            groups.setdefault((ccw, cw), []).append(i)
        by = [(np.array(ix), a, b) for (a, b), ix in groups.items()]
        self.pending.append((now - self.t0, (goal, speed, on, by)))
        self._take_commands()

    def _take_commands(self) -> None:
        """Act on the commands whose bus time the simulation has reached."""
        while self.pending and self.pending[0][0] <= self.t + 1e-12:
            _, (self.goal, self.speed, self.on, self.groups) = self.pending.pop(0)
            damping = np.where(self.on > 0, self.damping_on, self.damping_off)
            self.m.dof_damping[self.dadr] = damping

    def note_goal(self, now: float) -> None:
        if self.first_write is None:
            self.first_write = now - self.t0
            for t, duration, force in self.after_goal:  # --push: T after the first goal
                self.push(self.first_write + t, duration, force)

    def push(self, start: float, duration: float, force) -> None:
        """A force [N] (world axes) on the torso at its centre of mass from the simulation
        time ``start`` [s] for ``duration`` [s] (MuJoCo's ``xfrc_applied``, as our MuJoCo
        engine pushes)."""
        self.pushes.append((start, start + duration, np.asarray(force, dtype=float)))

    # ------------------------------------------------------------------ stepping
    def step(self) -> None:
        """One step ``dt``: the compliance law on every servo, then MuJoCo's substeps."""
        m, d = self.m, self.d
        self._take_commands()
        q = d.qpos[self.qadr]
        off = self.on == 0
        self.setpoint[off] = q[off]
        sp = servo.advance_setpoint(self.setpoint, self.goal, self.params, self.dt, self.speed)
        self.setpoint = sp
        err = self.sign * servo.error_ticks(self.setpoint, q, self.res)  # tick direction
        drive = self.drive
        for idx, ccw, cw in self.groups:
            e = err[idx]
            if ccw is cw:
                drive[idx] = servo.drive_torque(e, ccw)
            else:
                drive[idx] = np.where(e > 0, servo.drive_torque(e, ccw), servo.drive_torque(e, cw))
        drive *= self.on
        d.qfrc_applied[self.dadr] = self.sign * self.backlash(drive, self.dt)
        if self.pushes:
            on = [f for a, b, f in self.pushes if a <= self.t < b]
            self.engine.push(np.sum(on, axis=0) if on else np.zeros(3))
        for _ in range(self.substeps):
            mujoco.mj_step(m, d)
        self.k += 1
        if d.time < (self.k - 0.5) * self.dt:  # MuJoCo found its state not finite and reset it
            # (its warnings BADQACC, BADQVEL, BADQPOS): the horns stay where they were
            self.failure = f"t = {self.t:.4f} s: MuJoCo's state diverged (not finite)"
            mujoco.mj_resetData(m, d)
            d.qpos[:], d.qvel[:] = self.good
            mujoco.mj_forward(m, d)
        elif self.k % self.log_every == 0:
            self._record()

    def advance(self, now: float, budget: float = math.inf) -> bool:
        """Step toward the bus time ``now`` [s], computing at most ``budget`` [s]; whether
        it stepped. The lag left (bus time minus simulation time) is measured."""
        target = int((now - self.t0) / self.dt)
        if target <= self.k:
            return False
        start = time.perf_counter()
        while self.k < target:
            if self.failure is not None:  # diverged: time goes on, the state stays
                self.k = target
                break
            self.step()
            if time.perf_counter() - start > budget:
                break
        self.busy += time.perf_counter() - start
        lag = max(0.0, now - self.t0 - self.t)
        self.lag_max = max(self.lag_max, lag)
        self.lag_sum += lag
        self.lag_n += 1
        self.lag_late += lag > LAGGING
        self.behind = self.k < target
        return True

    def present(self, servos: list[EmulatedServo]) -> None:
        """Write the horns' state into the servos (position, speed and load words)."""
        q = self.d.qpos[self.qadr]
        v = self.d.qvel[self.dadr]
        ticks = self.zero + self.sign * q / self.res
        rate = self.sign * v / self.res  # [tick/s]
        duty = self.drive / self.params.stall_torque
        for i, s in enumerate(servos):
            s.pos = float(ticks[i])
            if isinstance(s, TwinServo):
                units = min(1023, int(round(abs(rate[i]) / s.motion.ticks_per_speed_unit)))
                s.speed_word = units | (0x400 if rate[i] < 0 and units else 0)
                load = min(1023, int(round(abs(duty[i]) * 1023)))
                s.load_word = load | (0x400 if duty[i] < 0 and load else 0)

    # ------------------------------------------------------------------ the log
    def _wrenches(self, q: np.ndarray) -> tuple[np.ndarray, int]:
        """The floor's wrench on each foot at its contact point at Pinocchio ``q`` (the
        state now), (k, 6); the number of floor contacts of other parts."""
        robot = self.robot
        pin.framesForwardKinematics(robot.model, robot.data, q)
        feet = list(self.setup.feet)
        pts = np.array([robot.data.oMf[robot.feet[f].contact_frame].translation for f in feet])
        W, _, n_other = floor_wrenches(self.engine.scene, self.d, feet, pts)
        return W, n_other

    def _record(self) -> None:
        """A row of the log: Pinocchio's state, the torques, the floor's wrenches at the
        row's instant (a mean over the row's MuJoCo steps, as our engine logs, would cost
        more than the steps: the log's ``zmp_centroidal`` is the row's impulse instead)."""
        robot, rows = self.robot, self.rows
        q, v = state(self.desc, self.d)
        W, n_other = self._wrenches(q)
        tau = np.zeros(robot.nv)
        vj = v[6:][self.col]
        tau[6:][self.col] = self.sign * self.drive - self.on * self.kemf * vj
        goal = self.setup.q0[7:].copy()
        goal[self.col] = self.goal
        sat = np.zeros(robot.n_joints)
        sat[self.col] = np.abs(self.drive) >= self.params.max_torque * (1 - 1e-12)
        self.good = (self.d.qpos.copy(), self.d.qvel.copy())
        for key, x in (("t", self.t), ("q", q), ("v", v), ("tau", tau), ("W", W),
                       ("goal", goal), ("sat", sat), ("other", n_other)):  # fmt: skip
            rows[key].append(x)
        if n_other and self.touch_other is None:
            self.touch_other = self.t
        if len(rows["t"]) > MAX_ROWS:  # a twin left running keeps the last MAX_ROWS
            for column in rows.values():
                del column[: MAX_ROWS // 10]

    def rate(self) -> float:
        """Simulated seconds per second of computing (the real-time factor it can reach)."""
        return self.t / self.busy if self.busy > 0 else float("nan")

    def timing(self) -> dict[str, Any]:
        """How the simulation kept the bus time (summary ``twin``)."""
        return {
            "lockstep": "stepped toward the bus time (time.monotonic) before each packet and "
            "between packets; a write acts from its bus time on; a read answers the state "
            "simulated so far (late by the lag)",
            "simulated_s": self.t,
            "compute_s": self.busy,
            "rate_x_real_time": self.rate(),
            "lag_max_s": self.lag_max,
            "lag_mean_s": self.lag_sum / self.lag_n if self.lag_n else 0.0,
            "lag_at_end_s": self.lag_end,
            "catch_ups": self.lag_n,
            "catch_ups_lagging": self.lag_late,
            "lag_threshold_s": LAGGING,
            "dt_s": self.dt,
            "substeps": self.substeps,
            "log_every_steps": self.log_every,
            "first_goal_t": self.first_write,
            "failure": self.failure,
            "monotonic_t0": self.t0,
            "pushes": [{"t": a, "duration": b - a, "force": f.tolist()} for a, b, f in self.pushes],
        }

    def close(self) -> None:
        self.engine.close()


class PhysicsBusModel(AxBusModel):
    """The bus of :class:`AxBusModel` whose servos are the twin's joints."""

    servo_type = TwinServo

    def __init__(self, setup: Setup, smap: ServoMap, supply_voltage: float, *,
                 now: float, log_every: int = 5):  # fmt: skip
        self.setup, self.smap, self.log_every = setup, smap, log_every
        self.twin: Twin | None = None
        ticks = smap.to_ticks(setup.q0[7:][[setup.robot.joint_names.index(c.joint)
                                            for c in smap.channels]])  # fmt: skip
        positions = {c.id: int(t) for c, t in zip(smap.channels, ticks, strict=True)}
        motion = Motion.from_servo_map(smap, supply_voltage)
        super().__init__(positions, motion, baudrate=smap.baudrate, realtime=True, now=now)

    def reset(self, now: float = 0.0) -> None:
        """Power-cycle: the servos and a new simulation from the start posture."""
        super().reset(now)
        pushes = self.twin.after_goal if self.twin is not None else []  # --push: each run's
        if self.twin is not None:
            self.twin.close()
        volts = self.motion.voltage / 10.0
        self.twin = Twin(self.setup, self.smap, now, self.log_every, volts)
        self.twin.after_goal = pushes
        self.ordered = [self.servo(c.id) for c in self.smap.channels]
        self.twin.command(self.ordered, self.twin.t0)
        self.drives = self._driving()
        self.twin.present(self.ordered)
        self.wrote = False  # the host wrote to the servos (a play ends when it leaves)

    def advance_to(self, now: float, budget: float = IDLE_BUDGET) -> None:
        assert self.twin is not None
        if self.twin.advance(now, budget):
            self.twin.present(self.ordered)
        self.behind = self.twin.behind

    def receive(self, data: bytes, now: float) -> list[tuple[float, bytes]]:
        assert self.twin is not None
        if not self.behind:
            self.advance_to(now, PACKET_BUDGET)
        before = self._writes()
        goals = self.stats.goal_packets
        out = super().receive(data, now)
        wrote = self._writes() != before
        self.wrote |= wrote
        if wrote or self._driving() != self.drives:  # a write, or an alarm's shutdown
            self.twin.command(self.ordered, now)
            self.drives = self._driving()
        if self.stats.goal_packets != goals:
            self.twin.note_goal(now)
        return out

    def catch_up(self, now: float) -> None:
        """At the end: the simulation to the bus time ``now``, whatever it costs."""
        assert self.twin is not None
        self.twin.lag_end = max(0.0, now - self.twin.t0 - self.twin.t)
        self.twin.advance(now)

    def _driving(self) -> bytes:
        """Torque Enable and Torque Limit of every servo (what an alarm changes)."""
        return b"".join(bytes(s.table[24:25] + s.table[34:36]) for s in self.ordered)

    def _writes(self) -> int:
        return sum(self.stats.packets.get(name, 0) for name in WRITES)

    def control(self, req: dict[str, Any], now: float) -> dict[str, Any] | None:
        """The twin's own control requests (None: not one): ``push`` (``force`` [N] x, y, z
        on the torso, ``duration`` [s], from now)."""
        if req.get("op") != "push" or self.twin is None:
            return None
        force = [float(x) for x in req["force"]]
        duration = float(req["duration"])
        if len(force) != 3 or not all(map(math.isfinite, [*force, duration])) or duration <= 0:
            return {"ok": False, "error": "push: force = [fx, fy, fz] [N], duration > 0 [s]"}
        self.twin.push(max(self.twin.t, now - self.twin.t0), duration, force)
        return {"ok": True, "t": now - self.twin.t0}

    def refresh(self) -> None:
        """After a control request changed a table (set, fault): read the commands again."""
        assert self.twin is not None
        self.twin.command(self.ordered, time.monotonic())


def alarm_bits(servos: list[EmulatedServo]) -> dict[int, list[str]]:
    """The alarms each servo reports now (for the summary)."""
    return {s.id: p.decode_error(s.alarms()) for s in servos if s.alarms()}
