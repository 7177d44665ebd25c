// The closed loop of stance.run.loop.closed_loop on our engine, fused (torque actuation, or
// the servos of servo_bank.hpp on goals made ahead):
// per step the phase switch of the contact schedule (lift-off drops a foot's rows, a
// touch-down welds it where it is on the floor plane and applies the inelastic impact),
// the law at a controller tick (zero-order hold) and at every switch, the semi-implicit
// step, one row of the log (stance.run.recorder.Recorder.record: the ZMP of the wrenches
// and the phase's support-polygon margin, CoM, torso pose, leg extension, sole corners), and
// the joint reference (stance.run.reference): the kinematic integration of the controller,
// or under the QP law the law's own solve integrated (SolvedReference: one QP a tick).
#pragma once

#include <pinocchio/algorithm/joint-configuration.hpp>

#include <chrono>

#include "controller.hpp"
#include "dynamics.hpp"
#include "impulses.hpp"
#include "laws.hpp"
#include "model.hpp"
#include "qp.hpp"
#include "servo_bank.hpp"
#include "support.hpp"

namespace sf
{
  // The leg joints: the joints of the full model whose v index some foot's leg uses.
  inline std::vector<int> leg_joints(const Model & m, const SfConfig & c)
  {
    std::vector<int> out;
    for (int j = 1; j < m.njoints; ++j)
      for (int i = 0; i < 6 * c.nfeet; ++i)
        if (m.joints[j].idx_v() == c.leg_v[i])
          out.push_back(j);
    return out;
  }

  typedef Eigen::Matrix<double, 2, 4> Corners2;

  struct Sim
  {
    Model model;
    Dynamics dyn;
    Controller ctrl;
    Law law;
    Soles soles;
    int nq, nv, n, k;
    double dt, control_dt, floor_z, max_err;
    int n_steps, every;
    std::vector<pin::JointIndex> hip, ankle;
    std::vector<Corners2> corners0; // per foot, world x-y at t = 0
    Vec3 torso_start;
    std::vector<pin::SE3> target0;               // per foot, at t = 0
    std::vector<std::vector<int>> phase_active;  // per phase: k flags
    int initial_phase;
    std::vector<int> switch_step, switch_phase;  // the steps where the phase changes
    // the current phase (of a run, or set by sf_set_contacts)
    std::vector<int> active;        // k flags, contact order
    int phase_count;                // phases entered - 1: the log's `phase`
    std::vector<double> poly;       // its support polygon, CCW
    std::vector<Corners2> corners_ref; // slip reference: where each foot last came down
    Vec impulse;                    // (6k) of the last touch-down, contact order
    int impulse_row;
    Vec wq, wv, wt, wqn, wvn; // the C functions' work vectors: no allocation per call
    Vec wqk;                  // kinematic_tick's
    Command kin;              // kinematic_tick's command
    // the QP law (law kind QP): its QP, whose solve is also the joint reference's
    std::unique_ptr<QPLaw> qp;
    int law_status, law_active; // the last tick's (the log's law_status, law_active)
    Vec3 push_force; int push_start, push_end; // [N] on the base's CoM, steps [start, end)

    Sim(const SfModelSpec & spec, const SfConfig & c)
    : model(build_model(spec))
    , dyn(model, c)
    , ctrl(model, leg_joints(model, c), c)
    , law(c, model.nv)
    , nq(model.nq), nv(model.nv), n(model.nv - 6), k(c.nfeet)
    , dt(c.dt), control_dt(c.control_dt), floor_z(c.floor_z), max_err(c.max_contact_error)
    , n_steps(c.n_steps), every(c.every)
    , torso_start(c.torso_start[0], c.torso_start[1], c.torso_start[2])
    , initial_phase(c.initial_phase)
    , switch_step(c.switch_step, c.switch_step + c.n_switches)
    , switch_phase(c.switch_phase, c.switch_phase + c.n_switches)
    , impulse(Vec::Zero(6 * c.nfeet)), impulse_row(-1)
    , wq(nq), wv(nv), wt(nv), wqn(nq), wvn(nv), wqk(nq)
    , law_status(0), law_active(0)
    , push_force(c.push_force ? Vec3(Eigen::Map<const Vec3>(c.push_force)) : Vec3::Zero())
    , push_start(c.push_start), push_end(c.push_end)
    {
      for (int i = 0; i < k; ++i)
      {
        hip.push_back((pin::JointIndex)c.hip_joint[i]);
        ankle.push_back((pin::JointIndex)c.ankle_joint[i]);
        soles.joint.push_back((pin::JointIndex)c.sole_joint[i]);
        Eigen::Matrix<double, 3, 4> cj;
        Corners2 c0;
        for (int j = 0; j < 4; ++j)
        {
          cj.col(j) = Eigen::Map<const Vec3>(c.sole_corners + 12 * i + 3 * j);
          c0.col(j) = Eigen::Map<const Vec2>(c.corners0 + 8 * i + 2 * j);
        }
        soles.corners.push_back(cj);
        corners0.push_back(c0);
      }
      target0 = dyn.target;
      for (int p = 0; p < c.n_phases; ++p)
        phase_active.emplace_back(c.phase_active + k * p, c.phase_active + k * (p + 1));
      if (initial_phase < 0 || initial_phase >= c.n_phases)
        throw std::invalid_argument("initial phase");
      for (int p : switch_phase)
        if (p < 0 || p >= c.n_phases)
          throw std::invalid_argument("switch phase");
      const Vec q0 = pin::neutral(model);
      start(q0);
    }

    // sf_qp_configure: the QP law's settings (law kind QP only).
    void configure_qp(const SfQPConfig & c)
    {
      if (law.kind != QP)
        throw std::invalid_argument("not a QP law");
      qp.reset(new QPLaw(c, soles.joint, nv));
    }

    const std::vector<LoadShare> * load() const
    {
      return law.use_load ? &law.load : nullptr;
    }

    // ------------------------------------------------------------------- the phases
    void set_active(const std::vector<int> & flags)
    {
      active = flags;
      std::vector<int> feet;
      for (int i = 0; i < k; ++i)
        if (active[i])
          feet.push_back(i);
      if (feet.empty())
        throw std::invalid_argument("a phase without a foot on the floor");
      dyn.set_active(feet);
    }

    // The support polygon of the active feet at q (Recorder.start_phase).
    void polygon_at(const Vec & q)
    {
      pin::forwardKinematics(model, dyn.data, q);
      poly = soles.polygon(active, dyn.data);
    }

    // The run's first phase at q0: the feet welded where they stand at t = 0.
    void start(const Vec & q0)
    {
      dyn.target = target0;
      dyn.free_joints();
      set_active(phase_active[initial_phase]);
      polygon_at(q0);
      corners_ref = corners0;
      phase_count = 0;
      impulse_row = -1;
      law_status = law_active = 0;
      if (qp)
        qp->reset();
    }

    // stance.run.loop._switch at step `row`, then Recorder.start_phase: kept feet keep
    // their welds, a landing foot is welded where it is (on the floor plane, flat) and
    // (`impacts`: our engine's) the impact changes v; its slip is measured from there.
    int switch_to(int p, const Vec & q, Vec & v, int row, bool impacts = true)
    {
      const std::vector<int> & next = phase_active[p];
      std::vector<int> landing;
      for (int i = 0; i < k; ++i)
        if (next[i] && !active[i])
          landing.push_back(i);
      for (int i : landing)
        dyn.target[i] = dyn.placed(i, q, floor_z);
      set_active(next);
      if (impacts && !landing.empty())
      {
        Vec v_plus(nv), lam(dyn.m);
        const int st = impact(dyn, q, v, v_plus, lam);
        if (st != OK)
          return st;
        v = v_plus;
        impulse.setZero();
        for (int j = 0; j < (int)dyn.act.size(); ++j)
          impulse.segment<6>(6 * dyn.act[j]) = lam.segment<6>(6 * j);
        impulse_row = row;
      }
      polygon_at(q); // also the placements of the corners at q
      for (int i : landing)
        corners_ref[i] = soles.world(i, dyn.data).topRows<2>();
      ++phase_count;
      return OK;
    }

    // The law at a controller tick on the active feet; true when it left the dynamics'
    // terms at (q, v) for the step to share.
    bool control(double t, const Vec & q, const Vec & v, Command & cmd, Vec & tau)
    {
      ctrl.command(t, q, v, 0, cmd, false, active.data());
      if (law.kind == QP) // leaves dyn's terms at (q, v), untouched
      {
        qp->tick(t, q, v, cmd, ctrl, dyn, active, load(), tau);
        law_status = qp->status;
        law_active = qp->active;
        return true;
      }
      law.torques(t, q, v, cmd, dyn, tau);
      return law.kind == INVERSE_DYNAMICS;
    }

    // The law's feedforward terms at a tick: row i of plan_tau, plan_v (the law's joint
    // torques and the robot's joint rates the servos' feedforward is made of).
    void log_plan(int i, const Vec & v, const Vec & tau, SfLog & L) const
    {
      Eigen::Map<Vec>(L.plan_tau + i * n, n) = tau.tail(n);
      Eigen::Map<Vec>(L.plan_v + i * n, n) = v.tail(n);
    }

    // SolvedReference.advance at a controller tick at row s: the law's solve there on the
    // robot's (q, v) (its accelerations qp->x, its torques tau, its command cmd) integrated
    // one control period; the joints kept inside their limits. Before the row's state steps.
    void solved_tick(const Vec & q, const Vec & v, const Vec & tau, const Command & cmd,
                     Vec & qk, Vec & vk, std::vector<double> & ref_sigma, SfLog & L, int s)
    {
      log_plan(s / every + 1, v, tau, L); // the goals' row this tick makes
      for (int i = 0; i < k; ++i)
      {
        const int ik = s * k + i;
        ref_sigma[i] = cmd.feet[i].sigma_min;
        L.tick_sigma[ik] = cmd.feet[i].sigma_min;
        L.tick_ext[ik] = L.leg_extension[ik]; // at q: the row's
      }
      vk = v + qp->x.head(nv) * control_dt;
      pin::integrate(model, q, vk * control_dt, qk);
      saturate(qk, vk, L.tick_limit + s * n);
    }

    // ------------------------------------------------------------------- one row
    // The ZMP of the wrenches (zmp_from_contacts: moved to the world origin and summed),
    // the feet in contact order, a free foot's wrench zero.
    Vec2 zmp_contacts() const
    {
      Vec6 w = Vec6::Zero();
      for (int j = 0; j < (int)dyn.act.size(); ++j)
      {
        const int i = dyn.act[j];
        const Vec3 f = dyn.F.segment<3>(6 * j);
        w.head<3>() += f;
        w.tail<3>() += dyn.F.segment<3>(6 * j + 3) + dyn.data.oMf[dyn.frame[i]].translation().cross(f);
      }
      return zmp_from_wrench(w, floor_z);
    }

    // Recorder.record for row `row` after dyn.solve at (q, v).
    void log_row(int row, double t, const Vec & q, const Vec & v, const Vec & tau,
                 const Command & cmd, const Vec & qk, const std::vector<double> & ref_sigma,
                 SfLog & L) const
    {
      const int m = 6 * k;
      Eigen::Map<Vec>(L.wrenches + row * m, m).setZero();
      Eigen::Map<Vec>(L.contact_err + row * m, m).setConstant(kNaN);
      Eigen::Map<Vec>(L.contact_vel + row * m, m).setConstant(kNaN);
      for (int j = 0; j < (int)dyn.act.size(); ++j)
      {
        const int o = row * m + 6 * dyn.act[j];
        Eigen::Map<Vec6>(L.wrenches + o) = dyn.F.segment<6>(6 * j);
        Eigen::Map<Vec6>(L.contact_err + o) = dyn.ec.segment<6>(6 * j);
        Eigen::Map<Vec6>(L.contact_vel + o) = dyn.vc.segment<6>(6 * j);
      }
      if (row == impulse_row)
        Eigen::Map<Vec>(L.impulse + row * m, m) = impulse;
      else
        Eigen::Map<Vec>(L.impulse + row * m, m).setZero();
      log_state(row, t, q, v, tau, cmd, zmp_contacts(), dyn.com(), L);
      log_reference(row, qk, ref_sigma, L);
      for (int j = 0; j < n; ++j) // held during this step (a joint arriving is held from the next)
        L.limit_active[row * n + j] = dyn.held[j] != 0 ? 1.0 : 0.0;
    }

    // The joint reference's part of row `row`: its joints, its legs' sigma_min, no tick yet.
    void log_reference(int row, const Vec & qk, const std::vector<double> & ref_sigma,
                       SfLog & L) const
    {
      for (int i = 0; i < k; ++i)
      {
        const int ik = row * k + i;
        L.ref_sigma_min[ik] = ref_sigma[i];
        L.tick_sigma[ik] = L.tick_ext[ik] = kNaN;
      }
      Eigen::Map<Vec>(L.joint_ref + row * n, n) = qk.tail(n);
      std::fill(L.tick_limit + row * n, L.tick_limit + (row + 1) * n, 0.0);
    }

    // JointReference.advance at a controller tick at row s (t = s dt): the kinematic
    // reference (qk, vk) integrated one control period on the active feet, its ticks
    // logged.
    void kinematic_tick(double t, int s, Vec & qk, Vec & vk, std::vector<double> & ref_sigma,
                        SfLog & L)
    {
      ctrl.command(t, qk, vk, 1, kin, ctrl.limit_dt > 0, active.data());
      for (int i = 0; i < k; ++i)
      {
        ref_sigma[i] = kin.feet[i].sigma_min;
        L.tick_sigma[s * k + i] = kin.feet[i].sigma_min;
        L.tick_ext[s * k + i] = ctrl.extension(hip[i], ankle[i]);
      }
      vk.tail(n) += kin.u * control_dt;
      pin::integrate(model, qk, vk * control_dt, wqk);
      qk.swap(wqk);
      if (ctrl.limit_dt > 0)
        saturate(qk, vk, L.tick_limit + s * n);
    }

    // What Recorder.record makes of the state alone, for every engine: row `row`'s t, q,
    // v, the torques, the ZMP (given) and its margin, the CoM (given), the torso, the
    // phase, the command's per-foot terms, the legs' extensions and the soles' heights and
    // slips, the law's status. Expects dyn.data's joint placements at q.
    void log_state(int row, double t, const Vec & q, const Vec & v, const Vec & tau,
                   const Command & cmd, const Vec2 & zmp, const Vec3 & com, SfLog & L) const
    {
      L.t[row] = t;
      Eigen::Map<Vec>(L.q + row * nq, nq) = q;
      Eigen::Map<Vec>(L.v + row * nv, nv) = v;
      Eigen::Map<Vec>(L.tau + row * nv, nv) = tau;
      double * qp = L.q_paper + row * nv;
      Eigen::Map<Vec3>(qp + 0) = matrix_to_rpy(quat_matrix(q.data() + 3, true));
      Eigen::Map<Vec3>(qp + 3) = q.head<3>();
      Eigen::Map<Vec>(qp + 6, n) = q.tail(n);
      Eigen::Map<Vec2>(L.zmp + 2 * row) = zmp;
      Eigen::Map<Vec3>(L.com + 3 * row) = com;
      L.zmp_margin[row] = signed_margin(zmp, poly);
      Eigen::Map<Vec3>(L.torso_pos + 3 * row) = q.head<3>();
      Eigen::Map<Vec3>(L.torso_rpy + 3 * row) = matrix_to_rpy(quat_matrix(q.data() + 3, false));
      Eigen::Map<Vec3>(L.torso_ref + 3 * row) = torso_start + ctrl.torso.at(t).s.head<3>();
      L.phase[row] = phase_count;
      for (int i = 0; i < k; ++i)
      {
        const SfFoot & fc = cmd.feet[i];
        const int ik = row * k + i;
        std::copy(fc.error, fc.error + 6, L.foot_err + 6 * ik);
        L.sigma_min[ik] = fc.sigma_min;
        L.damping[ik] = fc.damping;
        L.contact_active[ik] = active[i] ? 1.0 : 0.0;
        const Data & d = dyn.data; // at q
        L.leg_extension[ik] = (d.oMi[ankle[i]].translation() - d.oMi[hip[i]].translation()).norm();
        const Eigen::Matrix<double, 3, 4> w = soles.world(i, d);
        double slip = -std::numeric_limits<double>::infinity();
        for (int j = 0; j < 4; ++j)
        {
          L.sole_height[4 * ik + j] = w(2, j) - floor_z;
          slip = std::max(slip, (w.col(j).head<2>() - corners_ref[i].col(j)).norm());
        }
        L.sole_slip[ik] = slip;
      }
      L.law_status[row] = law_status;
      L.law_active[row] = law_active;
    }

    // JointReference._saturate: flag the joints on a limit, clip any beyond it and zero
    // their rates.
    void saturate(Vec & qk, Vec & vk, double * at) const
    {
      for (int j = 0; j < n; ++j)
      {
        const double x = qk[7 + j], lo = ctrl.lower[j], hi = ctrl.upper[j];
        at[j] = (x <= lo + 1e-9) || (x >= hi - 1e-9) ? 1.0 : 0.0;
        if (x < lo || x > hi)
        {
          qk[7 + j] = std::min(std::max(x, lo), hi);
          vk[6 + j] = 0.0;
        }
      }
    }

    // -------------------------------------------------------------------- the loop
    // closed_loop from q0, v0 = 0: the same order of operations and of checks.
    // stage_ns (5,): time spent in the law, the step, the log, the reference, the rest.
    // `servo`: servo actuation (the servos on their goals drive the joints; the controller
    // runs for the log only; the joint reference, made ahead, is the caller's to log).
    void run(const double * q0, SfLog & L, SfResult & res, double * stage_ns = nullptr,
             ServoDrive * servo = nullptr)
    {
      typedef std::chrono::steady_clock clk;
      clk::time_point mark = clk::now();
      auto lap = [&](int stage) {
        if (stage_ns == nullptr)
          return;
        const clk::time_point now = clk::now();
        stage_ns[stage] += std::chrono::duration<double, std::nano>(now - mark).count();
        mark = now;
      };
      if (law.kind == QP && !qp)
      {
        res.status = QP_NOT_CONFIGURED;
        res.rows = res.step = 0;
        return;
      }
      Vec q = Eigen::Map<const Vec>(q0, nq), v = Vec::Zero(nv);
      Vec qk = q, vk = Vec::Zero(nv), q_next(nq), v_next(nv), tau(nv);
      Command cmd;
      start(q);
      Vec tau_log(nv), tau_push(nv);
      auto tick = [&](double t) { // the law, or under servos the controller alone
        if (servo == nullptr)
          return control(t, q, v, cmd, tau);
        ctrl.command(t, q, v, 0, cmd, false, active.data());
        return false;
      };
      bool shared = tick(0.0);
      std::vector<double> ref_sigma(k);
      for (int i = 0; i < k; ++i)
        ref_sigma[i] = cmd.feet[i].sigma_min;
      std::fill(L.plan_tau, L.plan_tau + (n_steps + 1) * n, kNaN);
      std::fill(L.plan_v, L.plan_v + (n_steps + 1) * n, kNaN);
      if (law.kind == QP && !servo) // SolvedReference at t = 0: the first solve's feedforward
        log_plan(0, v, tau, L);
      res.status = OK;
      res.rows = 0;
      std::size_t next = 0;
      for (int s = 0; s <= n_steps; ++s)
      {
        const double t = s * dt;
        res.step = s;
        lap(4);
        const bool switched = next < switch_step.size() && switch_step[next] == s;
        if (switched)
        {
          const int st = switch_to(switch_phase[next++], q, v, s);
          if (st != OK)
          {
            res.status = st;
            return;
          }
        }
        if ((s % every == 0 && s > 0) || switched)
          shared = tick(t);
        else if (s > 0)
          shared = false;
        lap(0);
        if (!(q.allFinite() && v.allFinite()))
        {
          res.status = NONFINITE_STATE;
          return;
        }
        if (servo != nullptr)
          servo->torques(s, q, v, dt, tau, tau_log);
        const bool pushed = s >= push_start && s < push_end;
        if (pushed) // added to what the step applies only (NativeEngine.step)
          add_base_force(model, q, push_force, tau_push = tau);
        const int st = dyn.step(q, v, pushed ? tau_push : tau, dt, q_next, v_next, false, shared);
        if (st != OK || !dyn.a.allFinite())
        {
          res.status = st != OK ? st : NONFINITE_ACC;
          return;
        }
        lap(1);
        log_row(s, t, q, v, servo ? tau_log : tau, cmd, qk, ref_sigma, L);
        res.rows = s + 1;
        lap(2);
        const double err = dyn.ec.cwiseAbs().maxCoeff();
        if (err > max_err)
        {
          res.status = CONTACT_ERROR;
          res.value = err;
          return;
        }
        if (s == n_steps)
          break;
        if (dyn.stopping()) // a joint reached a limit: the inelastic stop, logged at row s + 1
        {
          Vec lam(dyn.m);
          const int sst = joint_stop(dyn, q_next, v_next, lam);
          if (sst != OK)
          {
            res.status = sst;
            return;
          }
          impulse.setZero();
          for (int j = 0; j < (int)dyn.act.size(); ++j)
            impulse.segment<6>(6 * dyn.act[j]) = lam.segment<6>(6 * j);
          impulse_row = s + 1;
        }
        if (s % every == 0 && law.kind == QP && !servo) // the law's solve, at the controller rate
        {
          solved_tick(q, v, tau, cmd, qk, vk, ref_sigma, L, s);
          lap(3);
        }
        q.swap(q_next);
        v.swap(v_next);
        if (s % every == 0 && law.kind != QP && !servo) // the joint reference, at the control rate
        {
          kinematic_tick(t, s, qk, vk, ref_sigma, L);
          lap(3);
        }
      }
    }
  };
} // namespace sf
