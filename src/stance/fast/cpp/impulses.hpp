// The impulsive projections of our engine, on a Dynamics' state and buffers: the touch-down
// impact (stance.engines.native.impact) and the inelastic stop of joints reaching a limit
// (stance.joint_limits.stop). Both project the velocity in the metric of H (no damping: an
// impulse sees none) onto the constraints' null space and report the floor's impulses.
#pragma once

#include "dynamics.hpp"

namespace sf
{
  // stance.joint_limits.stop at (q, v) = the state after a step with arrivals: they are
  // held from now on, and v is projected onto {Jc v = 0, v_j = 0 (held)} in the metric of
  // H; the contacts' impulses (m,) [N s], contact order. Leaves d.data at (q, v).
  inline int joint_stop(Dynamics & d, const Vec & q, Vec & v, Vec & impulse)
  {
    for (int j = 0; j < d.nv - 6; ++j)
      if (d.arriving[j] != 0)
      {
        d.held[j] = d.arriving[j];
        d.arriving[j] = 0;
      }
    d.resize_rows();
    d.terms(q, v);
    if (!d.factorise(d.data.M)) // H alone: an impulse sees no damping
      return H_NOT_PD;
    d.Y.col(0).setZero();
    d.Y.middleCols(1, d.m) = d.Jc.transpose();
    d.held_columns();
    d.Uiv(d.Y);
    d.DiZ = d.Dinv.asDiagonal() * d.Y;
    d.S.noalias() = d.Y.rightCols(d.M).transpose() * d.DiZ.rightCols(d.M);
    Vec rhs(d.M);
    rhs.head(d.m) = -d.vc;
    for (int i = 0; i < (int)d.hidx.size(); ++i)
      rhs[d.m + i] = -v[6 + d.hidx[i]];
    d.llt_S.compute(d.S);
    Vec lam = d.llt_S.info() == Eigen::Success
                ? Vec(d.llt_S.solve(rhs))
                : Vec(d.S.jacobiSvd(Eigen::ComputeThinU | Eigen::ComputeThinV).solve(rhs));
    if (!lam.allFinite())
      return NONFINITE_ACC;
    Vec dv = d.DiZ.rightCols(d.M) * lam;
    d.Utiv(dv);
    v += dv;
    impulse = lam.head(d.m);
    return OK;
  }

  // stance.engines.native.impact on the active feet at (q, v): the velocity projected
  // onto Jc v+ = 0 in the metric of H, v+ = v + H^-1 Jc^T Lambda, and the impulses
  // Lambda = -(Jc H^-1 Jc^T)^-1 Jc v (m,) [N s], floor on foot, in contact order.
  inline int impact(Dynamics & d, const Vec & q, const Vec & v, Vec & v_plus, Vec & impulse)
  {
    d.terms(q, v);
    if (!d.factorise(d.data.M)) // H alone: an impulse sees no damping
      return H_NOT_PD;
    d.Y.middleCols(1, d.m) = d.Jc.transpose();
    d.Uiv(d.Y);
    d.DiZ = d.Dinv.asDiagonal() * d.Y;
    const Mat Sc = d.Y.middleCols(1, d.m).transpose() * d.DiZ.middleCols(1, d.m);
    Eigen::LLT<Mat> llt(Sc);
    if (llt.info() != Eigen::Success)
      return NONFINITE_ACC;
    impulse = llt.solve(-d.vc);
    Vec dv = d.DiZ.middleCols(1, d.m) * impulse;
    d.Utiv(dv);
    v_plus = v + dv;
    return OK;
  }
} // namespace sf
