// The QP law's tasks in the world, for a plan with world references (a walk's, sampled in
// Python: WorldRefs): a swinging foot's contact frame toward its planned pose
// (stance.control.qp.QPLaw._world_foot) and the CoM's horizontal path (QPLaw._com),
// operation for operation.
#pragma once

#include <pinocchio/algorithm/center-of-mass.hpp>
#include <pinocchio/algorithm/frames.hpp>

#include <memory>

#include "controller.hpp"
#include "dynamics.hpp"
#include "rotations.hpp"

namespace sf
{
  // Swinging foot i's contact frame (linear, angular, world axes) toward the plan's pose at
  // t, the sole flat: its rows into J (6, nv), the acceleration they must give returned
  // (feedforward plus PD). Reads `dyn`'s data at (q, v), a = 0, with joint Jacobians.
  inline Vec6 world_foot_task(int i, double t, const Controller & ctrl, const Dynamics & dyn,
                              Mat6x & J)
  {
    const Model & model = dyn.model;
    // getFrameJacobian writes the frame's placement there again (the same value), as the
    // Python's does
    Data & data = const_cast<Data &>(dyn.data);
    const pin::FrameIndex fid = dyn.frame[i];
    const double * r = ctrl.world.world_foot(i, t);
    const Vec3 p_d(r[0], r[1], r[2]), pd_d(r[3], r[4], r[5]), pdd_d(r[6], r[7], r[8]);
    J.setZero();
    pin::getFrameJacobian(model, data, fid, LWA, J);
    const pin::SE3 & M = data.oMf[fid];
    const pin::Motion vel = pin::getFrameVelocity(model, data, fid, LWA);
    const pin::Motion acc = pin::getFrameClassicalAcceleration(model, data, fid, LWA);
    const Vec3 e_rot = pin::log3(Mat3(M.rotation() * rot_z(r[9]).transpose()));
    const Vec3 w_d(0.0, 0.0, r[10]), wd_d(0.0, 0.0, r[11]);
    Vec6 target;
    target.head<3>() = pdd_d + ctrl.kd * (pd_d - vel.linear()) +
                       ctrl.kp * (p_d - M.translation()) - acc.linear();
    target.tail<3>() = wd_d + ctrl.kd * (w_d - vel.angular()) - ctrl.kp * e_rot - acc.angular();
    return target;
  }

  // The CoM's horizontal rows (2, nv) into J's top and the acceleration they must give
  // (eq. 11 on the plan's CoM), from a kinematics pass of its own at (q, v) (the law's data
  // stays as it is; the Python's pass leaves the same values in its own).
  struct ComTask
  {
    std::unique_ptr<Data> data;
    Vec a0;

    Vec2 operator()(double t, const Vec & q, const Vec & v, const Controller & ctrl,
                    const Dynamics & dyn, Mat6x & J)
    {
      if (!data)
        data.reset(new Data(dyn.model));
      Data & d = *data;
      const double * r = ctrl.world.com_at(t);
      const auto & Jc = pin::jacobianCenterOfMass(dyn.model, d, q, true);
      J.setZero();
      J.topRows<2>() = Jc.topRows<2>();
      a0.setZero(dyn.nv);
      pin::centerOfMass(dyn.model, d, q, v, a0, true);
      const Vec3 c = d.com[0], cd = d.vcom[0], drift = d.acom[0];
      Vec2 target;
      for (int j = 0; j < 2; ++j)
        target[j] = r[6 + j] + ctrl.kd * (r[3 + j] - cd[j]) + ctrl.kp * (r[j] - c[j]) - drift[j];
      return target;
    }
  };
} // namespace sf
