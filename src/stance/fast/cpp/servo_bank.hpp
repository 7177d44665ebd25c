// The AX-12A bank of stance.servo (ServoBank: the set-points, the compliance law on whole
// ticks, the gears' play) and what stance.run.actuation.Actuation.torques makes of it at a
// step (ServoDrive: the drive on the goals the servos hold at that row, the gearbox
// friction where the engine does not apply it, the torque logged), operation for
// operation, for the library's loops on the servos (loop.hpp, mujoco_loop.hpp).
#pragma once

#include <algorithm>
#include <cmath>

#include "api.h"
#include "model.hpp"

namespace sf
{
  // stance.servo.ServoBank: the set-points and the gears' play, the compliance law.
  struct ServoBank
  {
    int n;
    double res, margin, slope, punch, lim, stall, backlash, omega0;
    Vec setpoint, engaged, gap; // [rad], the sign the gears are engaged in (0: not yet), [rad]

    ServoBank(const SfServos & c, int n_)
    : n(n_), res(c.resolution), margin(c.margin), slope(c.slope)
    , punch(std::min(c.punch, c.torque_limit)), lim(c.torque_limit), stall(c.stall_torque)
    , backlash(c.backlash), omega0(c.no_load_speed)
    , setpoint(c.setpoint0 ? Vec(Eigen::Map<const Vec>(c.setpoint0, n_)) : Vec::Zero(n_))
    , engaged(Vec::Zero(n_)), gap(Vec::Zero(n_))
    {}

    // drive(goal, q, dt, speed): advance_setpoint, error_ticks, drive_torque, Backlash.
    void drive(const double * goal, const double * speed, const Vec & qj, double dt, Vec & out)
    {
      for (int j = 0; j < n; ++j)
      {
        const double step = speed[j] * dt;
        if (std::isinf(step))
          setpoint[j] = goal[j];
        else
          setpoint[j] = setpoint[j] + std::min(std::max(goal[j] - setpoint[j], -step), step);
        const double e = std::nearbyint(setpoint[j] / res) - std::nearbyint(qj[j] / res);
        const double a = std::abs(e);
        const double ramp = punch + (lim - punch) * (a - margin) / slope;
        const double u = a <= margin ? 0.0 : (e > 0 ? 1.0 : -1.0) * std::min(lim, ramp);
        out[j] = stall * u;
      }
      if (backlash <= 0)
        return;
      for (int j = 0; j < n; ++j)
      {
        const double s = out[j] > 0 ? 1.0 : (out[j] < 0 ? -1.0 : 0.0);
        if (s != 0 && s != engaged[j])
        {
          if (engaged[j] != 0)
            gap[j] = backlash;
          engaged[j] = s;
        }
        if (gap[j] > 0)
        {
          gap[j] -= std::abs(out[j]) / stall * omega0 * dt;
          out[j] = 0.0;
        }
      }
    }
  };

  struct ServoDrive
  {
    const SfServos & c;
    ServoBank bank;
    int n;
    double top; // ServoParams.max_torque, less a rounding (Actuation's saturation test)
    Vec emf, inertia, qj, vj, drive;

    ServoDrive(const SfServos & c_, int n_)
    : c(c_), bank(c_, n_), n(n_), top(c_.torque_limit * c_.stall_torque * (1 - 1e-12))
    , emf(c_.emf ? Vec(Eigen::Map<const Vec>(c_.emf, n_)) : Vec::Zero(n_))
    , inertia(c_.inertia ? Vec(Eigen::Map<const Vec>(c_.inertia, n_)) : Vec::Zero(n_))
    , qj(n_), vj(n_), drive(n_)
    {
      if (c.goal == nullptr || c.speed == nullptr || c.saturated == nullptr)
        throw std::invalid_argument("servos: the goals or the saturation's log");
    }

    // Row s at (q, v): tau (nv) to apply (the drive, plus coulomb_friction where c.friction
    // > 0) and tau_log (nv) to log (less K_emf v); the saturation into c.saturated.
    void torques(int s, const Vec & q, const Vec & v, double dt, Vec & tau, Vec & tau_log)
    {
      qj = q.tail(n);
      vj = v.tail(n);
      bank.drive(c.goal + (std::size_t)s * n, c.speed + (std::size_t)s * n, qj, dt, drive);
      for (int j = 0; j < n; ++j)
        c.saturated[(std::size_t)s * n + j] = std::abs(drive[j]) >= top ? 1.0 : 0.0;
      tau.head<6>().setZero();
      tau.tail(n) = drive;
      if (c.friction > 0)
        for (int j = 0; j < n; ++j)
          tau[6 + j] += -std::min(std::max(inertia[j] * vj[j] / dt, -c.friction), c.friction);
      tau_log = tau;
      tau_log.tail(n) -= emf.cwiseProduct(vj);
    }
  };
} // namespace sf
