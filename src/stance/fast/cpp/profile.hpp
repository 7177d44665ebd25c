// sf_profile: the time of each piece of a closed-loop step, for docs/performance.md;
// sf_qp_profile: the QP law's tick, piece by piece (the paper's and a walk's states).
#pragma once

#include <algorithm>
#include <chrono>
#include <limits>

#include "loop.hpp"

namespace sf
{
  // Mean time [ns] of one call of f over reps calls: the best of 20 batches (robust to a busy
  // machine).
  template <class F> double best_of(int reps, F && f)
  {
    typedef std::chrono::steady_clock clk;
    double best = std::numeric_limits<double>::infinity();
    for (int b = 0; b < 20; ++b)
    {
      const auto t0 = clk::now();
      for (int i = 0; i < reps; ++i)
        f();
      best = std::min(best, std::chrono::duration<double, std::nano>(clk::now() - t0).count());
    }
    return best / reps;
  }

// Mean time [ns] over reps of the pieces of a closed-loop step at (q, v, tau):
  // [0] controller command (law), [1] relative kinematics, [2] one damped solve,
  // [3] dynamics solve, [4] its Pinocchio passes (FK, Jacobians, CRBA, RNEA) and contact
  // terms, [5] the contact terms alone, [6] the sparse factorisation of H, [7] the Schur
  // complement and its solve, [8] integrate, [9] the motion's floor wrench and CoM, [10] one
  // log row, [11] the bias forces h alone, [12] U^-1 [b, Jc^T], [13] S = Z^T D^-1 Z,
  // [14] LLT of S and its solve, [15] the singularity check of S. The profile of
  // docs/performance.md.
  inline int profile(Sim & s, const double * q, const double * v, const double * tau, int reps,
                     double * out)
  {
    Dynamics & d = s.dyn;
    const Vec qv = Eigen::Map<const Vec>(q, s.nq), vv = Eigen::Map<const Vec>(v, s.nv);
    const Vec tv = Eigen::Map<const Vec>(tau, s.nv);
    volatile double sink = 0.0;
    auto time = [&](auto && f) { return best_of(reps, f); };
    Command cmd;
    try
    {
      out[0] = time([&] { s.ctrl.command(0.1, qv, vv, 0, cmd, false, s.active.data()); });
      out[1] = time([&] { s.ctrl.kinematics(qv, vv); });
      const LegKin & Lk = s.ctrl.kin[0];
      Vec6 warm = s.ctrl.warm[0][0];
      out[2] = time([&] {
        double smin, lam2;
        sink = sink + dls_solve(Lk.Ja, Lk.drift, s.ctrl.thr, s.ctrl.maxd, smin, lam2, warm)[0];
      });
    }
    catch (const KinematicsFailure & e)
    {
      return e.status;
    }
    out[3] = time([&] { d.solve(qv, vv, tv, s.dt, false); });
    out[4] = time([&] { d.terms(qv, vv); });
    out[5] = time([&] { d.contact_terms(vv); });
    d.solve(qv, vv, tv, s.dt);
    const Mat M = d.data.M;
    out[6] = time([&] { sink = sink + d.factorise(M); });
    out[7] = time([&] {
      d.Y.rightCols(d.m) = d.Jc.transpose();
      d.Uiv(d.Y);
      d.DiZ = d.Dinv.asDiagonal() * d.Y;
      d.S.noalias() = d.Y.rightCols(d.m).transpose() * d.DiZ.rightCols(d.m);
      d.llt_S.compute(d.S);
      d.F = d.llt_S.solve(d.r);
    });
    out[11] = time([&] { d.bias_forces(); });
    d.solve(qv, vv, tv, s.dt);
    const int m = d.m;
    out[12] = time([&] {
      d.Y.rightCols(m) = d.Jc.transpose();
      d.Uiv(d.Y);
    });
    out[13] = time([&] {
      d.DiZ = d.Dinv.asDiagonal() * d.Y;
      d.S.noalias() = d.Y.rightCols(m).transpose() * d.DiZ.rightCols(m);
    });
    out[14] = time([&] {
      d.llt_S.compute(d.S);
      d.F = d.llt_S.solve(d.r);
    });
    out[15] = time([&] { sink = sink + d.rcond_of_S(false); });
    Vec qn(s.nq);
    out[8] = time([&] { pin::integrate(d.model, qv, s.dt * vv, qn); });
    d.solve(qv, vv, tv, s.dt);
    out[9] = time([&] { sink = sink + d.floor_wrench_from_motion()[0] + d.com()[0]; });
    std::vector<std::vector<double>> buf;
    auto col = [&](int size) {
      buf.emplace_back(size, 0.0);
      return buf.back().data();
    };
    const int k = s.k, nq = s.nq, nv = s.nv, n = s.n;
    SfLog L{col(1),     col(nq), col(nv), col(nv),    col(nv), col(6 * k), col(2),     col(1),
            col(3),     col(3),  col(3),  col(3),     col(6 * k), col(6 * k), col(6 * k), col(k),
            col(k),     col(n),  col(k),  col(k),     col(4 * k), col(k),   col(1),     col(k),
            col(6 * k), col(k),  col(k),  col(n),     col(n),     col(1),     col(1)};
    std::vector<double> sig(k, 0.0);
    try
    {
      out[10] = time([&] { s.log_row(0, 0.1, qv, vv, tv, cmd, qv, sig, L); });
    }
    catch (const KinematicsFailure & e)
    {
      return e.status;
    }
    return OK;
  }

  // Mean time [ns] over reps of the QP law's pieces at (t, q, v) on the current contacts
  // (a QP law's model only; 8 values): [0] its tick (the controller's command and the QP),
  // [1] the command alone, [2] the dynamics' terms, [3] the QP's build and bounds,
  // [4] proxsuite's update and solve, [5] the iterations of the last solve, [6] proxsuite's
  // update alone, [7] the count of active rows. Each the best of 20 batches of reps; the
  // solve is of the same problem each time, from the equality-constrained initial guess
  // (the settings' default), so it takes a tick's path. CompiledModel.qp_profile,
  // bench/bench_qp.py --profile.
  inline int qp_profile(Sim & s, double t, const double * q, const double * v, int reps,
                        double * out)
  {
    if (!s.qp)
      return QP_NOT_CONFIGURED;
    const Vec qv = Eigen::Map<const Vec>(q, s.nq), vv = Eigen::Map<const Vec>(v, s.nv);
    auto time = [&](auto && f) { return best_of(reps, f); };
    Command cmd;
    Vec tau(s.nv);
    QPLaw & qp = *s.qp;
    try
    {
      out[0] = time([&] { s.control(t, qv, vv, cmd, tau); });
      out[1] = time([&] { s.ctrl.command(t, qv, vv, 0, cmd, false, s.active.data()); });
    }
    catch (const KinematicsFailure & e)
    {
      return e.status;
    }
    out[2] = time([&] { s.dyn.terms(qv, vv); });
    out[3] = time([&] {
      qp.build(t, qv, vv, cmd, s.ctrl, s.dyn, s.active, s.load());
      qp.joint_bounds(qv, vv, s.ctrl.lower, s.ctrl.upper);
    });
    out[4] = time([&] { qp.solve(); });
    out[5] = qp.iterations;
    out[6] = time([&] { qp.qp->update(qp.Hq, qp.g, qp.A, qp.b, qp.C, qp.l, qp.u, qp.lb, qp.ub); });
    out[7] = time([&] { qp.active_rows(); });
    return OK;
  }
} // namespace sf
