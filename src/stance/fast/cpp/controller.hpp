// The operational-space controller of eq. (9)-(11): stance.control.operational, operation
// for operation: the reference foot (the scenario's, or the first foot on the floor when
// it is lifted) tracks its reference with eq. (11), the other feet on the floor get its
// acceleration transferred, a swinging foot tracks its own reference
// x0 + Delta_f - Delta_torso; eq. (10) by damped least squares on each leg.
#pragma once

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include <algorithm>

#include "dls.hpp"
#include "model.hpp"
#include "rotations.hpp"
#include "trajectory.hpp"

namespace sf
{
  // Pose, velocity, J_a and drift of one foot relative to the torso
  // (stance.kinematics.foot_jacobian_drift), position first.
  struct LegKin
  {
    Vec3 p, rpy;
    RpyTrig trig;
    Mat3 Einv; // J_theta(rpy)^-1
    Vec6 xdot, drift;
    Mat6 Ja;
  };

  struct Command
  {
    Vec u;                    // (n,) desired joint accelerations
    std::vector<SfFoot> feet; // contact order
  };

  struct Controller
  {
    Legs legs;
    Data data;
    int k, n;
    std::vector<pin::FrameIndex> frame;  // per foot, in the legs model
    std::vector<std::vector<int>> cols;  // per foot, legs v index of each leg_v entry
    std::vector<int> leg_v;              // (k * 6) full v indices
    std::vector<int> leg_q;              // (k * 6) full q indices
    std::vector<int> order;              // the feet, the scenario's reference foot first
    std::vector<Vec6> x0;
    std::vector<int> other;
    double kp, kd, arm_kp, arm_kd, thr, maxd, limit_dt;
    Vec lower, upper, other_q0;
    Trajectory torso;               // Delta(t)
    std::vector<Trajectory> foot;   // Delta_f(t) per foot
    std::vector<int> moves;         // 1 where the foot has its own trajectory
    WorldRefs world;                // a walk's references: they replace the profiles
    std::vector<LegKin> kin;
    mutable std::vector<Vec6> warm[2]; // per foot: the law's and the joint reference's
    Vec q_l, v_l, zero_l;
    Mat6x J;

    Controller(const Model & full, const std::vector<int> & leg_joints, const SfConfig & c)
    : legs(full, leg_joints)
    , data(legs.model)
    , k(c.nfeet)
    , n(full.nv - 6)
    , leg_v(c.leg_v, c.leg_v + 6 * c.nfeet)
    , order(c.ctrl_order, c.ctrl_order + c.nfeet)
    , other(c.other_joints, c.other_joints + c.n_other)
    , kp(c.kp), kd(c.kd), arm_kp(c.arm_kp), arm_kd(c.arm_kd)
    , thr(c.dls_threshold), maxd(c.dls_max_damping), limit_dt(c.limit_dt)
    , lower(Eigen::Map<const Vec>(c.lower, full.nv - 6))
    , upper(Eigen::Map<const Vec>(c.upper, full.nv - 6))
    , other_q0(Eigen::Map<const Vec>(c.other_q0, c.n_other))
    , foot(c.nfeet)
    , moves(c.foot_moves, c.foot_moves + c.nfeet)
    , kin(c.nfeet)
    {
      for (int i = 0; i < k; ++i)
      {
        frame.push_back((pin::FrameIndex)(c.contact_frame[i] + 1));
        std::vector<int> ci;
        for (int j = 0; j < 6; ++j)
        {
          ci.push_back(legs.v_legs[c.leg_v[6 * i + j]]);
          for (int jj = 1; jj < full.njoints; ++jj)
            if (full.joints[jj].idx_v() == c.leg_v[6 * i + j])
              leg_q.push_back(full.joints[jj].idx_q());
        }
        cols.push_back(ci);
        x0.push_back(Eigen::Map<const Vec6>(c.x0 + 6 * i));
      }
      for (int p = 0; p < c.n_profiles; ++p)
      {
        const Profile pr{c.profile_kind[p], c.profile_axis[p], c.profile_d[p], c.profile_tf[p],
                         c.profile_t0[p]};
        const int owner = c.profile_owner[p];
        (owner == 0 ? torso : foot.at(owner - 1)).profiles.push_back(pr);
      }
      world.load(c);
      warm[0].assign(k, Vec6::Ones());
      warm[1].assign(k, Vec6::Ones());
      q_l = Vec::Zero(legs.model.nq);
      v_l = zero_l = Vec::Zero(legs.model.nv);
      J = Mat6x::Zero(6, legs.model.nv);
    }

    // Relative kinematics of every foot: the legs model with the leg joints of (q, v).
    void kinematics(const Vec & q, const Vec & v)
    {
      for (int i = 0; i < legs.model.nq; ++i)
        q_l[i] = q[legs.q_full[i]];
      for (int i = 0; i < legs.model.nv; ++i)
        v_l[i] = v[legs.v_full[i]];
      pin::forwardKinematics(legs.model, data, q_l, v_l, zero_l);
      pin::computeJointJacobians(legs.model, data);
      pin::updateFramePlacements(legs.model, data);
      for (const int i : order)
      {
        LegKin & L = kin[i];
        const pin::SE3 & M = data.oMf[frame[i]];
        J.setZero();
        pin::getFrameJacobian(legs.model, data, frame[i], LWA, J);
        const pin::Motion tw = pin::getFrameVelocity(legs.model, data, frame[i], LWA);
        const pin::Motion acc = pin::getFrameClassicalAcceleration(legs.model, data, frame[i], LWA);
        L.p = M.translation();
        L.rpy = matrix_to_rpy(M.rotation());
        L.trig = RpyTrig(L.rpy);
        L.Einv = J_theta_inv(L.trig);
        const Mat3 & Einv = L.Einv;
        const Vec3 rpy_dot = Einv * tw.angular();
        for (int j = 0; j < 6; ++j)
          L.Ja.col(j) = J.col(cols[i][j]);
        L.Ja.bottomRows<3>() = (Einv * L.Ja.bottomRows<3>()).eval();
        L.drift.head<3>() = acc.linear();
        L.drift.tail<3>() = Einv * (acc.angular() - J_theta_dot(L.trig, rpy_dot) * rpy_dot);
        L.xdot << tw.linear(), rpy_dot;
      }
    }

    // OperationalSpaceController.foot_reference: desired pose, velocity, acceleration of
    // foot i relative to the torso, x0 - Delta (+ Delta_f for a foot with its own), or a
    // walk's (WalkReferences.relative).
    void foot_reference(int i, double t, Vec6 & x_d, Vec6 & xd_d, Vec6 & xdd_d) const
    {
      if (world.on())
      {
        world.relative(i, t, x_d, xd_d, xdd_d);
        return;
      }
      const Reference & r = torso.at(t);
      if (!moves[i])
      {
        x_d = x0[i] - r.s;
        xd_d = -r.sd;
        xdd_d = -r.sdd;
        return;
      }
      const Reference & f = foot[i].at(t);
      x_d = x0[i] + f.s - r.s;
      xd_d = f.sd - r.sd;
      xdd_d = f.sdd - r.sdd;
    }

    // OperationalSpaceController._respect_limits: the joints a semi-implicit step of
    // limit_dt would carry past a limit land on it and leave the task; the others solve
    // the rest by damped least squares; until none overshoots.
    Vec6 respect_limits(int i, const Vec & q, const Vec & v, const Vec6 & rhs, Vec6 u) const
    {
      const double dt = limit_dt;
      const Mat6 & Ja = kin[i].Ja;
      Vec6 qi, vi, lo, hi;
      for (int j = 0; j < 6; ++j)
      {
        const int jv = leg_v[6 * i + j];
        qi[j] = q[leg_q[6 * i + j]];
        vi[j] = v[jv];
        lo[j] = lower[jv - 6];
        hi[j] = upper[jv - 6];
      }
      bool free[6] = {true, true, true, true, true, true};
      for (int it = 0; it < 6; ++it)
      {
        const Vec6 q_next = qi + dt * (vi + dt * u);
        bool any = false;
        for (int j = 0; j < 6; ++j)
          if (free[j] && (q_next[j] > hi[j] || q_next[j] < lo[j]))
          {
            const double target = std::min(std::max(q_next[j], lo[j]), hi[j]);
            u[j] = ((target - qi[j]) / dt - vi[j]) / dt;
            free[j] = false;
            any = true;
          }
        if (!any)
          break;
        int nfree = 0;
        for (int j = 0; j < 6; ++j)
          nfree += free[j] ? 1 : 0;
        if (nfree == 0)
          continue;
        Mat Jf(6, nfree);
        Vec6 r = rhs;
        for (int j = 0, c = 0; j < 6; ++j)
        {
          if (free[j])
            Jf.col(c++) = Ja.col(j);
          else
            r -= Ja.col(j) * u[j];
        }
        double smin, lam2;
        const Vec uf = dls_solve_any(Jf, r, thr, maxd, smin, lam2);
        for (int j = 0, c = 0; j < 6; ++j)
          if (free[j])
            u[j] = uf[c++];
      }
      return u;
    }

    // OperationalSpaceController._leg: eq. (11) (or a given u_x), then eq. (10); with
    // `limits`, _respect_limits at the state (q, v).
    void leg(int i, double t, const Vec6 * u_given, SfFoot & out, bool limits, const Vec & q,
             const Vec & v) const
    {
      const LegKin & L = kin[i];
      Vec6 x, x_d, xd_d, xdd_d, e, u_x;
      x << L.p, L.rpy;
      foot_reference(i, t, x_d, xd_d, xdd_d);
      e = x - x_d;
      u_x = u_given ? *u_given : Vec6(xdd_d - kd * (L.xdot - xd_d) - kp * e);
      double smin, lam2;
      Vec6 u_q = dls_solve(L.Ja, u_x - L.drift, thr, maxd, smin, lam2, warm[limits ? 1 : 0][i]);
      if (limits)
        u_q = respect_limits(i, q, v, u_x - L.drift, u_q);
      Eigen::Map<Vec6>(out.x) = x;
      Eigen::Map<Vec6>(out.x_ref) = x_d;
      Eigen::Map<Vec6>(out.error) = e;
      Eigen::Map<Vec6>(out.u_x) = u_x;
      Eigen::Map<Vec6>(out.u_q) = u_q;
      out.sigma_min = smin;
      out.damping = lam2;
    }

    // transfer_acceleration: Featherstone's spatial translation, classical form.
    Vec6 transfer(const Vec6 & u_x, const LegKin & from, const LegKin & to) const
    {
      const Mat3 E_from = J_theta(from.trig);
      const Vec3 rd_from = from.xdot.tail<3>();
      const Vec3 omega = E_from * rd_from;
      const Vec3 omega_dot = E_from * u_x.tail<3>() + J_theta_dot(from.trig, rd_from) * rd_from;
      const Vec3 r = to.p - from.p;
      Vec6 out;
      out.head<3>() = u_x.head<3>() + omega_dot.cross(r) + omega.cross(omega.cross(r));
      const Mat3 & E_to_inv = to.Einv; // J_theta_inv(pose_to.rpy), the same number
      const Vec3 rd_to = E_to_inv * omega;
      out.tail<3>() = E_to_inv * (omega_dot - J_theta_dot(to.trig, rd_to) * rd_to);
      return out;
    }

    // OperationalSpaceController.command with the feet `active` (k flags, contact order;
    // null: all) on the floor; mode 0 commanded, 1 realized, 2 direct; with `limits`, the
    // controller of the joint reference (limit_dt).
    void command(double t, const Vec & q, const Vec & v, int mode, Command & cmd,
                 bool limits = false, const int * active = nullptr)
    {
      kinematics(q, v);
      cmd.u.setZero(n);
      cmd.feet.resize(k);
      int ref = -1;
      for (const int f : order) // the scenario's reference foot if on the floor, else the first
        if (active == nullptr || active[f])
        {
          ref = f;
          break;
        }
      if (ref < 0)
        throw std::invalid_argument("command: no foot on the floor");
      const SfFoot & fr = cmd.feet[ref];
      leg(ref, t, nullptr, cmd.feet[ref], limits, q, v);
      for (const int f : order)
      {
        if (f == ref)
          continue;
        if (mode == 2 || (active != nullptr && !active[f]))
          leg(f, t, nullptr, cmd.feet[f], limits, q, v);
        else
        {
          Vec6 u_src = Eigen::Map<const Vec6>(fr.u_x);
          if (mode == 1)
            u_src = kin[ref].Ja * Eigen::Map<const Vec6>(fr.u_q) + kin[ref].drift;
          const Vec6 u_x_f = transfer(u_src, kin[ref], kin[f]);
          leg(f, t, &u_x_f, cmd.feet[f], limits, q, v);
        }
      }
      for (int i = 0; i < k; ++i)
        for (int j = 0; j < 6; ++j)
          cmd.u[leg_v[6 * i + j] - 6] = cmd.feet[i].u_q[j];
      for (std::size_t i = 0; i < other.size(); ++i)
      {
        const int j = other[i];
        cmd.u[j] = -arm_kp * (q[7 + j] - other_q0[i]) - arm_kd * v[6 + j];
      }
    }

    // Hip-to-ankle distance of foot i from the last kinematics() [m].
    double extension(pin::JointIndex hip, pin::JointIndex ankle) const
    {
      return (data.oMi[legs.joint_of[ankle]].translation() -
              data.oMi[legs.joint_of[hip]].translation())
        .norm();
    }
  };
} // namespace sf
