"""The hardware path: play joint trajectories on Dynamixel AX servos (the paper's section V-B).

Imports nothing (no module here imports the package back); use the modules:

* :mod:`~stance.hardware.servo_map`: joint angles [rad] <-> servo ticks, from the robot file;
* :mod:`~stance.hardware.protocol`: Protocol 1.0 and the AX-12A control table, as data;
* :mod:`~stance.hardware.bus`: the bus on ``dynamixel-sdk`` (READ per servo, SYNC_WRITE);
* :mod:`~stance.hardware.port_lock`: one program on a port at a time (flock, TIOCEXCL);
* :mod:`~stance.hardware.trajectory_file`: the joint-trajectory CSV (a total reader);
* :mod:`~stance.hardware.budget`: bus time, sustainable rates, row budgets;
* :mod:`~stance.hardware.health`: the health check before anything moves;
* :mod:`~stance.hardware.schedule`: checks, resampling, ramp and stop rows;
* :mod:`~stance.hardware.watch`: the reads of every play cycle and their bounds;
* :mod:`~stance.hardware.stop`: stop policies and signals;
* :mod:`~stance.hardware.telemetry`: the play log and its summary;
* :mod:`~stance.hardware.player`: health, ramp, stream on deadlines, stop, hold;
* :mod:`~stance.hardware.poses`, :mod:`~stance.hardware.teach`, :mod:`~stance.hardware.mtn`:
  the owner's kit (named poses, teaching by hand, zero/sign check, RoboPlus motion files);
* :mod:`~stance.hardware.emulator`, :mod:`~stance.hardware.emulated_servo`,
  :mod:`~stance.hardware.emulator_server`: an AX-12A bus on a pseudo-terminal;
* :mod:`~stance.hardware.cli` (parsers), :mod:`~stance.hardware.session`,
  :mod:`~stance.hardware.commands`, :mod:`~stance.hardware.play_cli`, :mod:`~stance.hardware.options`:
  ``stance robot ...``.

Servo ticks exist only inside this package.
"""
