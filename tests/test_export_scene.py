"""``stance model export --format mjcf --scene`` writes the MuJoCo engine's scene (issue 25).

For the shipped paper and walk scenarios, in torque and servo actuation, the file the export
command writes (``--scenario NAME --actuation A``) is compared with the model the MuJoCo
engine runs (:class:`stance.engines.mujoco.MujocoEngine` on the setup ``stance simulate NAME
--engine mujoco --actuation A`` makes):

* every array of the compiled ``MjModel`` (531 of them: geom_friction, geom_solref,
  geom_solimp, geom_condim, geom_contype / conaffinity, geom_size / pos, dof_damping,
  dof_armature, dof_frictionloss, jnt_range, jnt_solref, body_mass, body_inertia, ...) and
  every number of ``opt`` (timestep, integrator, cone, impratio, noslip_iterations, ...) is
  *bit-equal*: the engine compiles the very text the export writes (nothing is patched after
  compiling), and the text writes each float in the shortest form that reads back exactly;
* the settings are the scenario's (timestep ``dt / substeps``, the soles' and floor's
  friction, solref, solimp, condim, the limits' solref) and, for servos, the joints carry the
  servos' armature, back-EMF damping and friction (not MuJoCo's defaults, as before);
* 300 ``mj_step`` (75 ms, the robot dropping onto its soles) from the keyframe ``initial``
  with zero ctrl give bit-equal qpos on both models.

The walk's setup takes about 1.5 s (its plan), so each setup is made once: the export
command's ``make_setup`` is memoised by its scenario, and the engine's side reuses it only
when it asks for an equal scenario (a different one would simply be made afresh).
"""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from stance import servo
from stance.cli import main
from stance.engines.mujoco import MujocoEngine
from stance.model.build import RobotModel
from stance.model.export import scene_xml
from stance.run import setup as run_setup
from stance.scenario import load_scenario

CASES = [("paper", "torque"), ("paper", "servo"), ("walk", "torque"), ("walk", "servo")]
STEPS = 300
ROBOTS = Path(__file__).resolve().parents[1] / "src" / "stance" / "robots"


@pytest.fixture(scope="module")
def memo_setup():
    made: list[tuple[object, run_setup.Setup]] = []
    make = run_setup.make_setup

    def memo(s, robot=None):
        for key, setup in made:
            if robot is None and key == s:
                return setup
        setup = make(s, robot)
        if robot is None:
            made.append((s, setup))
        return setup

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(run_setup, "make_setup", memo)
        yield memo


@pytest.fixture(scope="module", params=CASES, ids=[f"{n}-{a}" for n, a in CASES])
def case(request, memo_setup, tmp_path_factory):
    """(exported model, engine, setup, file text) of one scenario and actuation."""
    name, actuation = request.param
    out = tmp_path_factory.mktemp("scene") / f"{name}-{actuation}.xml"
    args = ["model", "export", "--format", "mjcf", "--scene", "--scenario", name]
    assert main([*args, "--actuation", actuation, "-o", str(out)]) == 0
    s = load_scenario(name).with_overrides(engine="mujoco", actuation=actuation)
    setup = memo_setup(s)
    engine = MujocoEngine.from_setup(setup)
    yield mujoco.MjModel.from_xml_path(str(out)), engine, setup, out.read_text()
    engine.close()


def _arrays(m: mujoco.MjModel) -> dict[str, np.ndarray]:
    out = {k: np.array(getattr(m, k)) for k in dir(m) if not k.startswith("_")}
    out = {k: x for k, x in out.items() if x.dtype.kind in "biuf" and x.ndim}
    for k in dir(m.opt):
        x = getattr(m.opt, k)
        if not k.startswith("_") and isinstance(x, (int, float, np.ndarray)):
            out[f"opt.{k}"] = np.array(x)
    return out


def test_the_file_is_the_text_the_engine_compiles(case):
    _, _, setup, text = case
    desc, s = setup.robot.description, setup.scenario
    assert text == scene_xml(desc, s, setup.q0_paper, setup.coulomb_friction)


def test_every_field_of_the_model_is_the_engines(case):
    exported, engine, _, _ = case
    a, b = _arrays(exported), _arrays(engine.model)
    assert a.keys() == b.keys() and len(a) > 500
    differ = [k for k in a if a[k].shape != b[k].shape or not np.array_equal(a[k], b[k])]
    assert differ == []


def test_the_settings_are_the_scenarios(case):
    m, _, setup, _ = case
    s = setup.scenario
    assert m.opt.timestep == s.dt / s.mj_substeps
    assert m.opt.integrator == mujoco.mjtIntegrator.__members__[f"mjINT_{s.mj_integrator.upper()}"]
    assert m.opt.cone == mujoco.mjtCone.__members__[f"mjCONE_{s.mj_cone.upper()}"]
    assert m.opt.impratio == s.mj_impratio
    contact = [m.geom("floor").id] + [
        m.geom(f.sole_frame + "_box").id for f in setup.robot.description.feet
    ]
    for g in contact:
        assert m.geom_friction[g].tolist() == [s.mj_friction, 0.005, 0.0001]
        assert m.geom_condim[g] == s.mj_condim
        assert m.geom_solref[g].tolist() == list(s.mj_solref)
        assert m.geom_solimp[g].tolist() == list(s.mj_solimp)
    assert (m.jnt_solref[1:] == s.mj_limit_solref).all()
    assert (m.dof_frictionloss[6:] == setup.coulomb_friction).all()
    assert (m.dof_frictionloss[:6] == 0).all()


def _joints(m: mujoco.MjModel, desc, attr: str) -> list[float]:
    """A joint attribute of the description, in MuJoCo's dof order."""
    value = {j.name: getattr(j, attr) for j in desc.joints}
    return [value[m.joint(j).name] for j in range(1, m.njnt)]


def test_servo_joints_carry_the_servos(case):
    """Torque: the robot file's armature and damping; servo: plus the servos' armature and
    back-EMF damping (:func:`stance.servo.servo_description`)."""
    m, _, setup, _ = case
    own = RobotModel.load(setup.scenario.robot).description
    want = servo.servo_description(own) if setup.scenario.actuation == "servo" else own
    np.testing.assert_array_equal(m.dof_armature[6:], _joints(m, want, "armature"))
    np.testing.assert_array_equal(m.dof_damping[6:], _joints(m, want, "damping"))
    emf = m.dof_damping[6:] - np.array(_joints(m, own, "damping"))
    assert (emf > 0.1).all() == (setup.scenario.actuation == "servo")  # K_emf ~ 0.24 N m s


def test_a_servo_bus_with_gearbox_armature_and_friction(memo_setup, tmp_path):
    """A robot file whose servos have gearbox armature and Coulomb friction: the export carries
    both (``armature``, ``frictionloss``), as the engine simulates them."""
    head, bus = (ROBOTS / "bioloid.toml").read_text().split("[servo_bus]\n")
    for key, value in (("armature", "2e-05"), ("friction", "0.02")):
        bus, n = re.subn(rf"\n{key} = [0-9.e+-]+ ", f"\n{key} = {value} ", bus, count=1)
        assert n == 1, key
    text = head + "[servo_bus]\n" + bus
    robot = tmp_path / "geared.toml"
    robot.write_text(text)
    out = tmp_path / "geared.xml"
    args = ["model", "export", "--format", "mjcf", "--scene", "--actuation", "servo"]
    assert main([*args, "-o", str(out), str(robot)]) == 0
    s = load_scenario("paper").with_overrides(engine="mujoco", actuation="servo", robot=str(robot))
    setup = memo_setup(s)
    engine = MujocoEngine.from_setup(setup)
    m = mujoco.MjModel.from_xml_path(str(out))
    a, b = _arrays(m), _arrays(engine.model)
    engine.close()
    assert [k for k in a if not np.array_equal(a[k], b[k])] == []
    assert (m.dof_frictionloss[6:] == 0.02).all() and (m.dof_frictionloss[:6] == 0).all()
    own = RobotModel.load(str(robot)).description
    np.testing.assert_array_equal(m.dof_armature[6:], np.array(_joints(m, own, "armature")) + 2e-05)


def test_the_same_steps_from_the_keyframe(case):
    exported, engine, _, _ = case
    qpos = []
    for m in (exported, engine.model):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("initial").id)
        for _ in range(STEPS):
            mujoco.mj_step(m, d)
        qpos.append(d.qpos.copy())
    moved = np.abs(qpos[0] - engine.model.key("initial").qpos).max()
    assert moved > 1e-6  # something happened: the robot settles onto its soles
    np.testing.assert_array_equal(qpos[0], qpos[1])


def test_perturbations_stay_out_of_the_file(memo_setup):
    """A sweep's perturbations scale the compiled model (the only post-compile step)."""
    from stance.engines.mujoco import build_scene

    setup = memo_setup(load_scenario("paper").with_overrides(engine="mujoco"))
    desc, s = setup.robot.description, setup.scenario
    plain = build_scene(desc, s, setup.q0_paper)
    joint = desc.joints[2].name
    scaled = build_scene(desc, s, setup.q0_paper, perturbations={(joint, "damping_scale"): 2.0})
    dof = plain.model.jnt_dofadr[plain.model.joint(joint).id]
    assert scaled.model.dof_damping[dof] == 2.0 * plain.model.dof_damping[dof]
    a, b = _arrays(plain.model), _arrays(scaled.model)
    assert [k for k in a if not np.array_equal(a[k], b[k])] == ["dof_damping"]


@pytest.mark.parametrize(
    "args, says",
    [
        (["--scene", "--scenario", "no-such-scenario"], "no-such-scenario"),
        (["--scenario", "walk"], "--scenario: valid only with --scene"),
        (["--actuation", "servo"], "--actuation: valid only with --scene"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(args, says, tmp_path, capsys):
    out = tmp_path / "scene.xml"
    assert main(["model", "export", "--format", "mjcf", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_scene_with_urdf_is_refused(capsys):
    assert main(["model", "export", "--format", "urdf", "--scenario", "walk"]) == 2
    assert "valid only with --format mjcf --scene" in capsys.readouterr().err


def test_a_scenario_with_another_floor(memo_setup, tmp_path):
    """--floor-z moves the floor (and nothing else) of the scenario's scene."""
    out = tmp_path / "low.xml"
    assert (
        main(
            [
                "model",
                "export",
                "--format",
                "mjcf",
                "--scene",
                "--floor-z",
                "-0.3",
                "--q0",
                "zero",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.geom("floor").pos[2] == -0.3
    s = memo_setup(load_scenario("paper").with_overrides(engine="mujoco")).scenario
    assert m.opt.timestep == s.dt / s.mj_substeps and m.geom("floor").friction[0] == 0.8
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert d.site("right_sole").xpos[2] == pytest.approx(-0.3, abs=1e-12)  # --q0 zero stands
