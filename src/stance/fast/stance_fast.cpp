// stance_fast: the compiled closed loop of stance (issues 7 and 11).
//
// One translation unit on Pinocchio's header-only algorithms and Eigen that reproduces
// stance.run.loop.closed_loop on our engine (stance.engines.native.NativeEngine), torque
// actuation, operation for operation:
//
//   cpp/controller.hpp  eq. (9)-(11): stance.control.operational (active and swing feet)
//   cpp/laws.hpp        eq. (12) (PaperLaw) and constrained inverse dynamics
//   cpp/qp.hpp          the whole-body QP law (QPLaw, proxsuite), wrench_cone.hpp its cones,
//                       world_tasks.hpp a walk's CoM and world swing-foot tasks
//   cpp/dynamics.hpp    eq. (1)-(4), the semi-implicit step, the touch-down impact
//   cpp/trajectory.hpp  eq. (5) profiles summed per axis, the plan's load shares, a walk's
//                       references as sampled in Python (WorldRefs)
//   cpp/support.hpp     ZMP, convex hull, signed margin
//   cpp/loop.hpp        the loop: contact schedule, law, step, log row, joint reference
//   cpp/plan_ahead.hpp  a QP plan's joint reference run ahead (servo actuation)
//   cpp/layout.hpp      the ABI's struct layout, checked against ctypes by a test
//   cpp/mujoco_step.hpp MuJoCo's substeps and floor wrenches on the binding's own
//                       mjModel / mjData (stance.engines.mujoco, libmujoco of the wheel)
//   cpp/mujoco_loop.hpp the loop on MuJoCo: the servos or the law, the substeps, the log
//                       row; cpp/mujoco_api.hpp the MuJoCo side's C functions
//   this file           the C functions (ctypes: stance/fast/_abi.py, _lib.py)
//
// Conventions are the Python code's (see stance.dynamics): Pinocchio q (quaternion
// x, y, z, w), v linear first, contact rows (x, y, z, roll, pitch, yaw) in world axes,
// wrenches (f, n) of the floor on the foot at the contact point. Nothing is allocated
// per step (only at a phase switch); the log is written into the caller's arrays.

#include <pinocchio/algorithm/joint-configuration.hpp>

#include <cstring>
#include <new>
#include <string>

#include "cpp/api.h"
#include "cpp/layout.hpp"
#include "cpp/loop.hpp"
#include "cpp/plan_ahead.hpp"
#include "cpp/profile.hpp"

using sf::Sim;
using sf::Vec;

namespace
{
  int fail(const sf::KinematicsFailure & e, SfResult * res)
  {
    if (res != nullptr)
    {
      res->status = e.status;
      res->value = e.pitch;
    }
    return e.status;
  }

  void copy_feet(const sf::Command & cmd, SfFoot * feet)
  {
    for (std::size_t i = 0; i < cmd.feet.size(); ++i)
      feet[i] = cmd.feet[i];
  }
} // namespace

#include "cpp/mujoco_api.hpp" // the C functions of the MuJoCo side

extern "C" {

int sf_version()
{
  return SF_ABI_VERSION;
}

// The layout of struct `which` (0..9: SfModelSpec, SfConfig, SfLog, SfResult, SfDynamics,
// SfFoot, SfQPConfig, SfQPTick, SfServos, SfMujocoLoop): out = [sizeof, n_fields, offset_0, size_0, ...] (at most cap numbers) and its
// field names "Name:field0,field1,..." into names (cap_names bytes). Returns the numbers
// written, -1 for no such struct or too small a buffer.
int sf_layout(int which, long long * out, int cap, char * names, int cap_names)
{
  const std::vector<sf::StructLayout> & all = sf::layouts();
  if (which < 0 || which >= (int)all.size())
    return -1;
  const sf::StructLayout & s = all[which];
  const int count = 2 + 2 * (int)s.fields.size();
  std::string text = std::string(s.name) + ":";
  for (std::size_t i = 0; i < s.fields.size(); ++i)
    text += (i ? "," : "") + std::string(s.fields[i].name);
  if (count > cap || (int)text.size() + 1 > cap_names)
    return -1;
  out[0] = (long long)s.size;
  out[1] = (long long)s.fields.size();
  for (std::size_t i = 0; i < s.fields.size(); ++i)
  {
    out[2 + 2 * i] = (long long)s.fields[i].offset;
    out[3 + 2 * i] = (long long)s.fields[i].size;
  }
  std::memcpy(names, text.c_str(), text.size() + 1);
  return count;
}

void * sf_new(const SfModelSpec * spec, const SfConfig * config)
{
  try
  {
    return new Sim(*spec, *config);
  }
  catch (...)
  {
    return nullptr;
  }
}

void sf_free(void * h)
{
  delete static_cast<Sim *>(h);
}

// The QP law's settings for a run whose law is the QP (SfConfig.law 2), before sf_run and
// the stage calls; the arrays are copied. Returns 0, -1 for another law or invalid settings.
int sf_qp_configure(void * h, const SfQPConfig * config)
{
  try
  {
    static_cast<Sim *>(h)->configure_qp(*config);
  }
  catch (...)
  {
    return -1;
  }
  return sf::OK;
}

// The whole closed loop from q0, v0 = 0 (stance.run.loop.closed_loop). stage_ns (5,)
// when given: nanoseconds spent in the law, the step, the log, the joint reference and
// the loop itself (the profile of a real run, timer overhead included).
int sf_run(void * h, const double * q0, SfLog * log, SfResult * res, double * stage_ns)
{
  Sim & s = *static_cast<Sim *>(h);
  res->value = 0.0;
  try
  {
    s.run(q0, *log, *res, stage_ns);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  return res->status;
}

// The loop of sf_run under servo actuation (`servos`: their goals at every row, made
// ahead; cpp/servo_bank.hpp). Returns as sf_run, -1 for servos without goals.
int sf_run_servos(void * h, const double * q0, const SfServos * servos, SfLog * log,
                  SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  res->value = 0.0;
  try
  {
    sf::ServoDrive drive(*servos, s.n);
    s.run(q0, *log, *res, nullptr, &drive);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  catch (const std::invalid_argument &)
  {
    return -1;
  }
  return res->status;
}

// The feet on the floor for the stage functions below (the run sets its own): active (k,)
// flags, targets (k, 12) their welds (null: kept), q the posture whose soles make the
// support polygon (null: kept). Returns 0, or -1 for a set without a foot.
int sf_set_contacts(void * h, const int * active, const double * targets, const double * q)
{
  Sim & s = *static_cast<Sim *>(h);
  if (targets != nullptr)
    for (int i = 0; i < s.k; ++i)
      s.dyn.target[i] = sf::se3_from(targets + 12 * i);
  try
  {
    s.set_active(std::vector<int>(active, active + s.k));
  }
  catch (const std::invalid_argument &)
  {
    return -1;
  }
  if (q != nullptr)
    s.polygon_at(Eigen::Map<const Vec>(q, s.nq));
  return sf::OK;
}

// The support polygon of the current contacts (CCW) into out (2 x up to cap vertices);
// returns its vertex count.
int sf_polygon(void * h, double * out, int cap)
{
  const Sim & s = *static_cast<Sim *>(h);
  const int nv = (int)s.poly.size() / 2;
  for (int i = 0; i < std::min(nv, cap); ++i)
  {
    out[2 * i] = s.poly[2 * i];
    out[2 * i + 1] = s.poly[2 * i + 1];
  }
  return nv;
}

// One semi-implicit step (stance.integrator.step) from (q, v) under tau on the current
// contacts; out may be null.
int sf_step(void * h, const double * q, const double * v, const double * tau, double * q_next,
            double * v_next, SfDynamics * out)
{
  Sim & s = *static_cast<Sim *>(h);
  sf::Dynamics & d = s.dyn;
  s.wq = Eigen::Map<const Vec>(q, s.nq);
  s.wv = Eigen::Map<const Vec>(v, s.nv);
  s.wt = Eigen::Map<const Vec>(tau, s.nv);
  const int st = d.step(s.wq, s.wv, s.wt, s.dt, s.wqn, s.wvn, out != nullptr);
  if (st != sf::OK)
    return st;
  const int m = d.m;
  if (out != nullptr)
  {
    Eigen::Map<Vec>(out->a, s.nv) = d.a;
    Eigen::Map<Vec>(out->wrenches, m) = d.F.head(m);
    Eigen::Map<Vec>(out->contact_acc, m) = d.Jc * d.a + d.drift;
    Eigen::Map<Vec>(out->uc, m) = d.uc;
    Eigen::Map<Vec>(out->ec, m) = d.ec;
    Eigen::Map<Vec>(out->vc, m) = d.vc;
    out->kkt_rcond = d.rcond;
    out->rank_deficient = d.deficient ? 1 : 0;
    out->stopped = 0;
    if (out->limit_active != nullptr)
      for (int j = 0; j < s.n; ++j)
        out->limit_active[j] = d.held[j] != 0 ? 1.0 : 0.0;
    if (out->impulse_after != nullptr)
      Eigen::Map<Vec>(out->impulse_after, m).setZero();
  }
  if (d.stopping()) // a joint reached a limit: the inelastic stop (stance.joint_limits.stop)
  {
    Vec lam(m);
    const int sst = sf::joint_stop(d, s.wqn, s.wvn, lam);
    if (sst != sf::OK)
      return sst;
    if (out != nullptr)
    {
      out->stopped = 1;
      if (out->impulse_after != nullptr)
        Eigen::Map<Vec>(out->impulse_after, m) = lam;
    }
  }
  Eigen::Map<Vec>(q_next, s.nq) = s.wqn;
  Eigen::Map<Vec>(v_next, s.nv) = s.wvn;
  return sf::OK;
}

// The touch-down impact (stance.engines.native.impact) at (q, v) on the current contacts:
// v_plus (nv,) and the impulses (m,) in their order.
int sf_impact(void * h, const double * q, const double * v, double * v_plus, double * impulse)
{
  Sim & s = *static_cast<Sim *>(h);
  s.wq = Eigen::Map<const Vec>(q, s.nq);
  s.wv = Eigen::Map<const Vec>(v, s.nv);
  Vec lam(s.dyn.m);
  const int st = sf::impact(s.dyn, s.wq, s.wv, s.wvn, lam);
  if (st != sf::OK)
    return st;
  Eigen::Map<Vec>(v_plus, s.nv) = s.wvn;
  Eigen::Map<Vec>(impulse, s.dyn.m) = lam;
  return sf::OK;
}

// The dynamics alone, timed without a Python call per step: one semi-implicit step from
// each of the n states (Q (n, nq), V (n, nv), T (n, nv)), e.g. a logged run; the next
// states are written to Qn, Vn when given.
int sf_dynamics_replay(void * h, int n, const double * Q, const double * V, const double * T,
                       double * Qn, double * Vn)
{
  Sim & s = *static_cast<Sim *>(h);
  for (int i = 0; i < n; ++i)
  {
    s.wq = Eigen::Map<const Vec>(Q + (std::size_t)i * s.nq, s.nq);
    s.wv = Eigen::Map<const Vec>(V + (std::size_t)i * s.nv, s.nv);
    s.wt = Eigen::Map<const Vec>(T + (std::size_t)i * s.nv, s.nv);
    const int st = s.dyn.step(s.wq, s.wv, s.wt, s.dt, s.wqn, s.wvn, false);
    if (st != sf::OK)
      return st;
    if (Qn != nullptr)
      Eigen::Map<Vec>(Qn + (std::size_t)i * s.nq, s.nq) = s.wqn;
    if (Vn != nullptr)
      Eigen::Map<Vec>(Vn + (std::size_t)i * s.nv, s.nv) = s.wvn;
  }
  return sf::OK;
}

// OperationalSpaceController.command (transfer 0 commanded, 1 realized, 2 direct) with the
// feet `active` (k flags; null: all) on the floor: u (n,) and feet (k,) in contact order.
int sf_command(void * h, double t, const double * q, const double * v, int transfer,
               const int * active, double * u, SfFoot * feet, SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  const Vec qv = Eigen::Map<const Vec>(q, s.nq), vv = Eigen::Map<const Vec>(v, s.nv);
  sf::Command cmd;
  try
  {
    s.ctrl.command(t, qv, vv, transfer, cmd, false, active);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  Eigen::Map<Vec>(u, s.n) = cmd.u;
  copy_feet(cmd, feet);
  return sf::OK;
}

// The run's law (PaperLaw or InverseDynamicsLaw) at (t, q, v) on the current contacts:
// tau (nv,), the command u (n,) and feet (k,), and for inverse dynamics the planned
// wrenches (m,) in contact order (wrenches may be null).
int sf_law(void * h, double t, const double * q, const double * v, double * tau, double * u,
           SfFoot * feet, double * wrenches, SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  if (s.law.kind == sf::QP && !s.qp)
    return sf::QP_NOT_CONFIGURED;
  const Vec qv = Eigen::Map<const Vec>(q, s.nq), vv = Eigen::Map<const Vec>(v, s.nv);
  sf::Command cmd;
  try
  {
    s.control(t, qv, vv, cmd, s.wt);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  Eigen::Map<Vec>(tau, s.nv) = s.wt;
  Eigen::Map<Vec>(u, s.n) = cmd.u;
  copy_feet(cmd, feet);
  if (wrenches != nullptr && s.law.kind == sf::INVERSE_DYNAMICS)
    Eigen::Map<Vec>(wrenches, s.dyn.m) = s.law.F;
  if (wrenches != nullptr && s.law.kind == sf::QP)
    Eigen::Map<Vec>(wrenches, s.dyn.m) = s.qp->F;
  return sf::OK;
}

// One tick of the QP law (QPLaw.__call__) at (t, q, v) on the current contacts, its solver
// kept from the previous call (as the Python law keeps its own): tau (nv,), the command u
// (n,) and feet (k,), and what the QP found (accelerations, wrenches, status, size).
int sf_qp_law(void * h, double t, const double * q, const double * v, double * tau, double * u,
              SfFoot * feet, SfQPTick * out, SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  if (s.law.kind != sf::QP || !s.qp)
    return sf::QP_NOT_CONFIGURED;
  const Vec qv = Eigen::Map<const Vec>(q, s.nq), vv = Eigen::Map<const Vec>(v, s.nv);
  sf::Command cmd;
  try
  {
    s.control(t, qv, vv, cmd, s.wt);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  Eigen::Map<Vec>(tau, s.nv) = s.wt;
  Eigen::Map<Vec>(u, s.n) = cmd.u;
  copy_feet(cmd, feet);
  const sf::QPLaw & qp = *s.qp;
  Eigen::Map<Vec>(out->a, s.nv) = qp.x.head(s.nv);
  Eigen::Map<Vec>(out->wrenches, s.dyn.m) = qp.F;
  out->status = qp.status;
  out->active = qp.active;
  out->n_x = (int)qp.g.size();
  out->n_eq = (int)qp.b.size();
  out->n_in = (int)qp.l.size();
  out->iterations = qp.iterations;
  out->solver_status = qp.solver_status;
  out->resolves = (int)qp.resolves;
  return sf::OK;
}

// The QP law's per-tick cost without a Python call per tick: `n` ticks at the states
// (t (n,), Q (n, nq), V (n, nv)) on the current contacts, in order (the solver kept between
// them); tau (n, nv) written when given. Returns 0 or the first failure's status.
int sf_qp_replay(void * h, int n, const double * t, const double * Q, const double * V,
                 double * T, SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  if (s.law.kind != sf::QP || !s.qp)
    return sf::QP_NOT_CONFIGURED;
  sf::Command cmd;
  try
  {
    for (int i = 0; i < n; ++i)
    {
      s.wq = Eigen::Map<const Vec>(Q + (std::size_t)i * s.nq, s.nq);
      s.wv = Eigen::Map<const Vec>(V + (std::size_t)i * s.nv, s.nv);
      s.control(t[i], s.wq, s.wv, cmd, s.wt);
      if (T != nullptr)
        Eigen::Map<Vec>(T + (std::size_t)i * s.nv, s.nv) = s.wt;
    }
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  return sf::OK;
}

// One row of the log (stance.run.recorder.Recorder.record) into row 0 of `row`: the state
// (q, v) at t, the torques applied, what the step finds there on the current contacts,
// the law's command at (t, q, v), the joint reference (n,) and its sigma_min (k,).
int sf_row(void * h, double t, const double * q, const double * v, const double * tau,
           const double * joint_ref, const double * ref_sigma, SfLog * row, SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  const Vec qv = Eigen::Map<const Vec>(q, s.nq), vv = Eigen::Map<const Vec>(v, s.nv);
  const Vec tv = Eigen::Map<const Vec>(tau, s.nv);
  Vec qk = qv;
  qk.tail(s.n) = Eigen::Map<const Vec>(joint_ref, s.n);
  sf::Command cmd;
  try
  {
    s.ctrl.command(t, qv, vv, 0, cmd, false, s.active.data());
    const int st = s.dyn.solve(qv, vv, tv, s.dt);
    if (st != sf::OK)
      return st;
    s.log_row(0, t, qv, vv, tv, cmd, qk, std::vector<double>(ref_sigma, ref_sigma + s.k), *row);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  return sf::OK;
}

// The plan at t: owner 0 the torso's displacement, 1 + i foot i's own motion; s, sd, sdd
// (6,) each (TorsoTrajectory.evaluate). Returns -1 for no such owner.
int sf_reference(void * h, double t, int owner, double * s6, double * sd6, double * sdd6)
{
  const Sim & s = *static_cast<Sim *>(h);
  if (owner < 0 || owner > s.k)
    return -1;
  const sf::Reference & r = (owner == 0 ? s.ctrl.torso : s.ctrl.foot[owner - 1]).at(t);
  Eigen::Map<sf::Vec6>{s6} = r.s;
  Eigen::Map<sf::Vec6>{sd6} = r.sd;
  Eigen::Map<sf::Vec6>{sdd6} = r.sdd;
  return sf::OK;
}

// Foot i's load share at t (Plan.load_share; 1 without breakpoints or load shares).
double sf_load_share(void * h, int foot, double t)
{
  const Sim & s = *static_cast<Sim *>(h);
  if (foot < 0 || foot >= s.k)
    return std::numeric_limits<double>::quiet_NaN();
  return s.law.load[foot].at(t);
}

// Mean time [ns] of the pieces of a closed-loop step at (q, v, tau): see cpp/profile.hpp.
int sf_profile(void * h, const double * q, const double * v, const double * tau, int reps,
               double * out)
{
  return sf::profile(*static_cast<Sim *>(h), q, v, tau, reps, out);
}

// Mean time [ns] of the QP law's pieces at (t, q, v) on the current contacts (8 values):
// see cpp/profile.hpp. QP_NOT_CONFIGURED for another law.
int sf_qp_profile(void * h, double t, const double * q, const double * v, int reps, double * out)
{
  return sf::qp_profile(*static_cast<Sim *>(h), t, q, v, reps, out);
}

// PlannedReference run ahead on the QP law of handle h (cpp/plan_ahead.hpp): m ticks at
// t (m,), active (m, k) flags, from (q0, v0); the solver kept from the previous call.
int sf_plan_ahead(void * h, int m, const double * t, const int * active, const double * q0,
                  const double * v0, double * Q, double * V, double * TAU, double * SIGMA,
                  double * EXT, double * AT, SfResult * res)
{
  Sim & s = *static_cast<Sim *>(h);
  if (s.law.kind != sf::QP || !s.qp)
    return sf::QP_NOT_CONFIGURED;
  return sf::plan_ahead(s, m, t, active, q0, v0, Q, V, TAU, SIGMA, EXT, AT, *res);
}

// stance.zmp.floor_support_margin of n rows in one call (the walk metrics' post-pass): see
// cpp/support.hpp floor_margins.
void sf_floor_margins(int n, int k, const double * corners, const int * on_floor,
                      const int * loaded, const double * zmp, double * out)
{
  sf::floor_margins(n, k, corners, on_floor, loaded, zmp, out);
}

} // extern "C"

#include "cpp/batch_api.hpp" // the C functions of a run's setup and post-pass
