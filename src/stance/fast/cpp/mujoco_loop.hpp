// The closed loop of stance.run.loop.closed_loop on MuJoCo, fused (issue 26 item 2): per
// log step the phase switch of the contact schedule (the controller's feet and the contact
// errors' welds; MuJoCo finds its own contacts), what drives the joints, a push on the
// base, MuJoCo's substeps and floor wrenches (mujoco_step.hpp) and the row
// Recorder.record makes, on MuJoCo's own mjModel / mjData (the Python binding's, by
// address). What drives the joints:
// * servo actuation: the controller's command at a tick for the log (no torque of the law
//   is applied) and the servos (stance.servo.ServoBank.drive: the set-point moved towards
//   the goal at its Moving Speed, the compliance law on whole ticks, the gears' play) on
//   the goals the player's stream holds at that row; the goals, the joint reference and
//   its ticks are made ahead in Python (the reference never reads the robot);
// * torque actuation: the law at a tick and at a switch (Sim::control, held between
//   ticks), and its joint reference after the row: under the QP law its own solve
//   integrated (Sim::solved_tick), else the kinematic one (Sim::kinematic_tick).
// The gearbox friction is MuJoCo's frictionloss (MujocoEngine.joint_friction_applied). The
// Python loop stays the reference (--step python, or a per-step callback);
// tests/test_fast_mujoco_loop.py holds them together.
#pragma once

#include <mujoco/mujoco.h>

#include <cmath>
#include <memory>

#include "api.h"
#include "loop.hpp"
#include "mujoco_step.hpp"
#include "servo_bank.hpp"

namespace sf
{
  struct MujocoLoop
  {
    Sim & sim;
    const mjModel * m;
    mjData * d;
    SfMujocoLoop c;
    SfLog L;
    std::unique_ptr<ServoDrive> servo; // servo actuation (null: the law's torques)
    int n, k, s, sole_max;
    std::size_t next;
    bool pushing;
    std::vector<int> foot_of, perm, joint_of, limited, counts;
    Vec q, v, applied, tau, zero; // the torques applied and logged
    std::vector<double> points, W, qacc;
    Command cmd;
    Vec qk, vk, tau_law;           // torque actuation: the joint reference, the law's torques
    std::vector<double> ref_sigma; // its legs' sigma_min

    MujocoLoop(Sim & sim_, const mjModel * m_, mjData * d_, const SfMujocoLoop & c_,
                   const SfLog & log)
    : sim(sim_), m(m_), d(d_), c(c_), L(log)
    , servo(c_.servos ? new ServoDrive(*c_.servos, sim_.n) : nullptr), n(sim_.n), k(sim_.k), s(0)
    , sole_max(0), next(0), pushing(false)
    , foot_of(c_.foot_of, c_.foot_of + m_->ngeom), perm(c_.perm, c_.perm + sim_.n)
    , joint_of(c_.joint_of, c_.joint_of + m_->njnt), limited(m_->njnt), counts(2)
    , q(sim_.nq), v(sim_.nv), applied(sim_.nv), tau(sim_.nv), zero(Vec::Zero(sim_.nv))
    , points(3 * sim_.k), W(6 * sim_.k), qacc(m_->nv)
    , qk(sim_.nq), vk(Vec::Zero(sim_.nv)), tau_law(Vec::Zero(sim_.nv)), ref_sigma(sim_.k)
    {
      if (m->nq != sim.nq || m->nv != sim.nv || m->njnt != sim.n + 1)
        throw std::invalid_argument("MuJoCo's model is not the robot's");
      if (c.torque && ((sim.law.kind == QP && !sim.qp) || c.q_ref0 == nullptr))
        throw std::invalid_argument("torque actuation: the QP law or the reference's start");
      if (!c.torque && !servo)
        throw std::invalid_argument("servo actuation without its servos");
      state();
      sim.start(q); // the feet welded where they stood at t = 0, the polygon where they stand
      if (!c.torque)
      {
        sim.ctrl.command(0.0, q, v, 0, cmd, false, sim.active.data());
        return;
      }
      // the closed loop's start: the law at t = 0 (before the contacts settled, where they
      // did: its sigma_min starts the joint reference), then at the state the run starts
      qk = Eigen::Map<const Vec>(c.q_ref0, sim.nq);
      if (c.q_before != nullptr)
        sim.control(0.0, Eigen::Map<const Vec>(c.q_before, sim.nq), zero, cmd, tau_law);
      for (int i = 0; i < k; ++i)
        ref_sigma[i] = cmd.feet.empty() ? 0.0 : cmd.feet[i].sigma_min;
      sim.control(0.0, q, v, cmd, tau_law);
      if (c.q_before == nullptr)
        for (int i = 0; i < k; ++i)
          ref_sigma[i] = cmd.feet[i].sigma_min;
      std::fill(L.plan_tau, L.plan_tau + (std::size_t)(sim.n_steps + 1) * n, kNaN);
      std::fill(L.plan_v, L.plan_v + (std::size_t)(sim.n_steps + 1) * n, kNaN);
      if (sim.law.kind == QP) // SolvedReference at t = 0: the feedforward of the first solve
        sim.log_plan(0, v, tau_law, L);
    }

    // stance.engines.mujoco.state: Pinocchio's (q, v) of MuJoCo's qpos, qvel.
    void state()
    {
      const double * p = d->qpos;
      const double nrm = std::sqrt(p[3] * p[3] + p[4] * p[4] + p[5] * p[5] + p[6] * p[6]);
      q.head<3>() = Eigen::Map<const Vec3>(p);
      q[3] = p[4] / nrm;
      q[4] = p[5] / nrm;
      q[5] = p[6] / nrm;
      q[6] = p[3] / nrm;
      const Mat3 R = Eigen::Quaterniond(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix();
      v.head<3>() = R.transpose() * Eigen::Map<const Vec3>(d->qvel);
      v.segment<3>(3) = Eigen::Map<const Vec3>(d->qvel + 3);
      for (int j = 0; j < n; ++j)
      {
        q[7 + perm[j]] = p[7 + j];
        v[6 + perm[j]] = d->qvel[6 + j];
      }
    }

    // Rows s .. to - 1 (or until the run stops): res.status OK while it goes on.
    void run(int to, SfResult & res)
    {
      res.status = OK;
      to = std::min(to, sim.n_steps + 1);
      for (; s < to; ++s)
      {
        res.step = s;
        const double t = s * sim.dt;
        state();
        const bool switched = next < sim.switch_step.size() && sim.switch_step[next] == s;
        if (switched)
          sim.switch_to(sim.switch_phase[next++], q, v, s, false);
        const bool tick = (s % sim.every == 0 && s > 0) || switched;
        if (c.torque)
        {
          if (tick)
            sim.control(t, q, v, cmd, tau_law);
          applied = tau = tau_law;
        }
        else
        {
          if (tick)
            sim.ctrl.command(t, q, v, 0, cmd, false, sim.active.data());
          servo->torques(s, q, v, sim.dt, applied, tau);
        }
        if ((c.pushing[s] != 0) != pushing)
        {
          pushing = !pushing;
          for (int a = 0; a < 3; ++a)
            d->xfrc_applied[6 * c.base_body + a] = pushing ? c.push[a] : 0.0;
        }
        for (int i = 0; i < 6; ++i)
          d->qfrc_applied[i] = 0.0;
        for (int j = 0; j < n; ++j)
          d->qfrc_applied[6 + j] = applied[6 + perm[j]];
        // the kinematics at (q, v): the contact points, the contact errors, the row's
        pin::forwardKinematics(sim.model, sim.dyn.data, q, v, zero);
        pin::computeJointJacobians(sim.model, sim.dyn.data);
        sim.dyn.contact_terms(v);
        for (int i = 0; i < k; ++i)
          Eigen::Map<Vec3>(points.data() + 3 * i) =
            sim.dyn.data.oMf[sim.dyn.frame[i]].translation();
        if (mujoco_step(m, d, c.substeps, c.mean, c.floor, foot_of.data(), points.data(), k,
                        W.data(), counts.data(), qacc.data(), limited.data()) != 0)
        {
          res.status = MUJOCO_FAILED;
          return;
        }
        sole_max = std::max(sole_max, counts[0]);
        log_row(t);
        res.rows = s + 1;
        if (counts[1] > 0)
        {
          res.status = FELL;
          return;
        }
        if (c.torque && s < sim.n_steps && s % sim.every == 0) // the joint reference's tick
        {
          if (sim.law.kind == QP)
            sim.solved_tick(q, v, tau_law, cmd, qk, vk, ref_sigma, L, s);
          else
            sim.kinematic_tick(t, s, qk, vk, ref_sigma, L);
        }
      }
    }

    // Recorder.record of row s: MuJoCo's wrenches on every foot, the contact errors of the
    // feet the schedule has on the floor, the joints MuJoCo holds at a limit.
    void log_row(double t)
    {
      const int mk = 6 * k;
      Vec6 w = Vec6::Zero(); // zmp_from_contacts: the wrenches moved to the origin, summed
      for (int i = 0; i < k; ++i)
      {
        const Vec3 f = Eigen::Map<const Vec3>(W.data() + 6 * i);
        const Vec3 p = Eigen::Map<const Vec3>(points.data() + 3 * i);
        w.head<3>() += f;
        w.tail<3>() += Eigen::Map<const Vec3>(W.data() + 6 * i + 3) + p.cross(f);
      }
      double * Wr = L.wrenches + (std::size_t)s * mk;
      std::copy(W.begin(), W.end(), Wr);
      Eigen::Map<Vec>(L.contact_err + (std::size_t)s * mk, mk).setConstant(kNaN);
      Eigen::Map<Vec>(L.contact_vel + (std::size_t)s * mk, mk).setConstant(kNaN);
      const Dynamics & dyn = sim.dyn;
      for (int j = 0; j < (int)dyn.act.size(); ++j)
      {
        const std::size_t o = (std::size_t)s * mk + 6 * dyn.act[j];
        Eigen::Map<Vec6>(L.contact_err + o) = dyn.ec.segment<6>(6 * j);
        Eigen::Map<Vec6>(L.contact_vel + o) = dyn.vc.segment<6>(6 * j);
      }
      sim.log_state(s, t, q, v, tau, cmd, zmp_from_wrench(w, sim.floor_z), dyn.com(), L);
      if (c.torque)
        sim.log_reference(s, qk, ref_sigma, L);
      double * lim = L.limit_active + (std::size_t)s * n;
      std::fill(lim, lim + n, 0.0);
      for (int j = 0; j < m->njnt; ++j)
        if (limited[j] && joint_of[j] >= 0)
          lim[joint_of[j]] = 1.0;
    }
  };
} // namespace sf
