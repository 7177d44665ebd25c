// stance.run.reference.PlannedReference run ahead (ReplayedReference) in one call: the QP
// law on the plan's own state at each controller tick, its accelerations integrated one
// control period, the joints kept inside their limits (issue 26). Its feet follow the
// contact schedule: a foot that joins the plan's contacts is welded where the plan has it
// (on the floor plane, flat), the others keep their welds. The plan never reads the
// robot, so it can be made before a run; the Python ticks (PlannedReference.advance on
// stance.fast.law.CompiledLaw) stay the reference, and tests/test_plan_ahead.py holds them
// together.
#pragma once

#include "loop.hpp"

namespace sf
{
  // m ticks at times t (m,) with active (m, k) flags, from the plan's (q0, v0): Q (m + 1,
  // nq) and V (m + 1, nv) the plan's state before each tick and after the last; per tick
  // TAU (m, nv) the law's torques, SIGMA (m, k) its command's sigma_min, EXT (m, k) the
  // legs' hip-to-ankle distances at the tick's q, AT (m, n) 1 where a joint sits on a
  // limit after it. Returns OK, or a kinematics failure's status (the tick's index in
  // res.step).
  inline int plan_ahead(Sim & sim, int m, const double * t, const int * active,
                        const double * q0, const double * v0, double * Q, double * V,
                        double * TAU, double * SIGMA, double * EXT, double * AT, SfResult & res)
  {
    const int nq = sim.nq, nv = sim.nv, n = sim.n, k = sim.k;
    Vec q = Eigen::Map<const Vec>(q0, nq), v = Eigen::Map<const Vec>(v0, nv), tau(nv), qn(nq);
    Command cmd;
    Eigen::Map<Vec>(Q, nq) = q;
    Eigen::Map<Vec>(V, nv) = v;
    for (int i = 0; i < m; ++i)
    {
      res.step = i;
      const int * next = active + (std::size_t)i * k;
      if (!std::equal(next, next + k, sim.active.begin()))
      {
        for (int f = 0; f < k; ++f)
          if (next[f] && !sim.active[f])
            sim.dyn.target[f] = sim.dyn.placed(f, q, sim.floor_z);
        sim.set_active(std::vector<int>(next, next + k));
      }
      try
      {
        sim.control(t[i], q, v, cmd, tau);
      }
      catch (const KinematicsFailure & e)
      {
        res.status = e.status;
        res.value = e.pitch;
        return e.status;
      }
      Eigen::Map<Vec>(TAU + (std::size_t)i * nv, nv) = tau;
      const Data & d = sim.dyn.data; // at q (the law's terms)
      for (int f = 0; f < k; ++f)
      {
        SIGMA[(std::size_t)i * k + f] = cmd.feet[f].sigma_min;
        EXT[(std::size_t)i * k + f] =
          (d.oMi[sim.ankle[f]].translation() - d.oMi[sim.hip[f]].translation()).norm();
      }
      v = v + sim.qp->x.head(nv) * sim.control_dt;
      pin::integrate(sim.model, q, v * sim.control_dt, qn);
      q.swap(qn);
      sim.saturate(q, v, AT + (std::size_t)i * n);
      Eigen::Map<Vec>(Q + (std::size_t)(i + 1) * nq, nq) = q;
      Eigen::Map<Vec>(V + (std::size_t)(i + 1) * nv, nv) = v;
    }
    res.status = OK;
    return OK;
  }
} // namespace sf
