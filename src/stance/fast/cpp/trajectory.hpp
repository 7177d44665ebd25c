// Eq. (5) and what a plan is made of: stance.trajectory (Profile, TorsoTrajectory: a sum of
// time-shifted profiles, each on one axis), stance.run.plan.Plan.load_share, and a walk's
// world references as the Python sampled them at the loop's steps (WorldRefs).
#pragma once

#include <cmath>
#include <stdexcept>
#include <vector>

#include "api.h"

#include "model.hpp"

namespace sf
{
  struct Profile
  {
    int kind; // 0 ramp (5a, 5b), 1 swing (5c)
    int axis; // 0..5: x, y, z, roll, pitch, yaw
    double d, tf, t0;

    // stance.trajectory.Profile.evaluate: displacement, velocity, acceleration at t [s].
    void evaluate(double t_abs, double & s, double & sd, double & sdd) const
    {
      const double t = t_abs - t0;
      const double w = 2.0 * M_PI / tf;
      const bool active = (t >= 0.0) && (t <= tf);
      const double tc = std::min(std::max(t, 0.0), tf);
      if (kind == 0)
      {
        const double p = d / tf;
        s = p * (tc - std::sin(w * tc) / w);
        sd = active ? p * (1.0 - std::cos(w * tc)) : 0.0;
        sdd = active ? p * w * std::sin(w * tc) : 0.0;
      }
      else
      {
        s = d / 2.0 * (1.0 - std::cos(w * tc));
        sd = active ? d / 2.0 * w * std::sin(w * tc) : 0.0;
        sdd = active ? d / 2.0 * (w * w) * std::cos(w * tc) : 0.0;
      }
    }
  };

  struct Reference // a six-axis displacement at one instant, (6,) each
  {
    double t = std::numeric_limits<double>::quiet_NaN();
    Vec6 s, sd, sdd;
  };

  // stance.trajectory.TorsoTrajectory: the profiles summed per axis, in their order.
  struct Trajectory
  {
    std::vector<Profile> profiles;
    mutable Reference cache; // the law, the log and the joint reference ask for one instant

    const Reference & at(double t) const
    {
      if (!(cache.t == t))
      {
        cache.s.setZero();
        cache.sd.setZero();
        cache.sdd.setZero();
        for (const Profile & p : profiles)
        {
          double s, sd, sdd;
          p.evaluate(t, s, sd, sdd);
          cache.s[p.axis] += s;
          cache.sd[p.axis] += sd;
          cache.sdd[p.axis] += sdd;
        }
        cache.t = t;
      }
      return cache;
    }
  };

  // stance.run.plan.Plan.load_share: breakpoints (t, share) joined by the ramp of eq. (5a);
  // no breakpoints: share 1.
  struct LoadShare
  {
    std::vector<double> t, a;

    double at(double x_t) const
    {
      const int n = (int)t.size();
      if (n == 0)
        return 1.0;
      if (x_t <= t[0])
        return a[0];
      for (int i = 0; i + 1 < n; ++i)
        if (x_t <= t[i + 1])
        {
          const double x = (x_t - t[i]) / (t[i + 1] - t[i]);
          return a[i] + (a[i + 1] - a[i]) * (x - std::sin(2 * M_PI * x) / (2 * M_PI));
        }
      return a[n - 1];
    }
  };
  // A walk's references (stance.walk.references.WalkReferences), sampled in Python at every
  // step where the law or the joint reference runs (SfConfig.ref_*): row r of step s holds
  // exactly the values the Python loop's law gets at t = s dt.
  struct WorldRefs
  {
    int k = 0;
    double dt = 0.0;
    std::vector<int> row;            // per step, -1: not sampled
    std::vector<double> rel, world, com; // (rows, k, 18), (rows, k, 12), (rows, 9)

    bool on() const { return !row.empty(); }

    void load(const SfConfig & c)
    {
      if (c.n_ref_rows <= 0)
        return;
      const int R = c.n_ref_rows;
      k = c.nfeet;
      dt = c.dt;
      row.assign(c.ref_row, c.ref_row + c.n_steps + 1);
      for (const int r : row)
        if (r >= R)
          throw std::invalid_argument("ref_row");
      rel.assign(c.ref_rel, c.ref_rel + R * k * 18);
      world.assign(c.ref_world, c.ref_world + R * k * 12);
      com.assign(c.ref_com, c.ref_com + R * 9);
    }

    // The row of t = s dt; -1 where none was sampled (the caller then gets NaN).
    int at(double t) const
    {
      const long s = std::lround(t / dt);
      return s >= 0 && s < (long)row.size() ? row[s] : -1;
    }

    // Foot i's pose relative to the torso, its rate and acceleration at t.
    void relative(int i, double t, Vec6 & x, Vec6 & xd, Vec6 & xdd) const
    {
      const int r = at(t);
      if (r < 0)
      {
        x.setConstant(kNaN);
        xd = xdd = x;
        return;
      }
      const double * p = rel.data() + (r * k + i) * 18;
      x = Eigen::Map<const Vec6>(p);
      xd = Eigen::Map<const Vec6>(p + 6);
      xdd = Eigen::Map<const Vec6>(p + 12);
    }

    // Foot i's contact frame in the world at t: p, p_dot, p_ddot, yaw, yaw rate, yaw acc.
    const double * world_foot(int i, double t) const
    {
      static const std::vector<double> none(12, std::numeric_limits<double>::quiet_NaN());
      const int r = at(t);
      return r < 0 ? none.data() : world.data() + (r * k + i) * 12;
    }

    // The CoM at t: c, c_dot, c_ddot.
    const double * com_at(double t) const
    {
      static const std::vector<double> none(9, std::numeric_limits<double>::quiet_NaN());
      const int r = at(t);
      return r < 0 ? none.data() : com.data() + r * 9;
    }
  };
} // namespace sf
