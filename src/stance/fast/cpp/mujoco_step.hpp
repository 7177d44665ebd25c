// The MuJoCo side of stance.engines.mujoco.MujocoEngine.step in one C call (issue 26): the
// substeps of one log step on MuJoCo's own mjModel / mjData (the Python binding's, by
// address: the same physics, the same memory), the floor-on-foot wrenches of each
// substep (floor_wrenches), the first substep's acceleration and active joint limits, and
// the checks, without a Python call per substep or per contact. The Pinocchio side (the
// state's conversion, the feet's contact points, the contact terms) stays in Python.
#pragma once

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace sf
{
  // stance.engines.mujoco.floor_wrenches: the floor-on-foot wrenches (f [N], n [N m]) at
  // the feet's contact points `points` (k x 3, world), added to W (k x 6, row-major), in
  // MuJoCo's contact order (np.add.at's); `foot_of[g]` the foot of geom g (-1: not a sole).
  // counts[0]: sole-floor contacts, counts[1]: floor contacts of other geoms (a fall).
  inline void floor_wrenches(const mjModel * m, const mjData * d, int floor, const int * foot_of,
                             const double * points, double * W, int * counts)
  {
    counts[0] = counts[1] = 0;
    for (int i = 0; i < d->ncon; ++i)
    {
      const mjContact & c = d->contact[i];
      const int g1 = c.geom[0], g2 = c.geom[1];
      if (g1 != floor && g2 != floor)
        continue;
      const int other = g1 == floor ? g2 : g1;
      const int foot = other >= 0 ? foot_of[other] : -1;
      if (foot < 0)
      {
        ++counts[1];
        continue;
      }
      ++counts[0];
      mjtNum f6[6];
      mj_contactForce(m, d, i, f6);
      const double sign = other == g2 ? 1.0 : -1.0; // the force on geom 2 is +frame^T f
      const mjtNum * fr = c.frame;                 // rows: the normal, the tangents (world)
      double f[3], t[3], r[3];
      for (int a = 0; a < 3; ++a)
      {
        f[a] = sign * (fr[a] * f6[0] + fr[3 + a] * f6[1] + fr[6 + a] * f6[2]);
        t[a] = sign * (fr[a] * f6[3] + fr[3 + a] * f6[4] + fr[6 + a] * f6[5]);
        r[a] = c.pos[a] - points[3 * foot + a];
      }
      double * w = W + 6 * foot;
      w[0] += f[0];
      w[1] += f[1];
      w[2] += f[2];
      w[3] += t[0] + (r[1] * f[2] - r[2] * f[1]); // n = torque + r x f
      w[4] += t[1] + (r[2] * f[0] - r[0] * f[2]);
      w[5] += t[2] + (r[0] * f[1] - r[1] * f[0]);
    }
  }

  // MujocoEngine.step after qfrc_applied is set: `substeps` mj_step; after the first, the
  // check (_check: MuJoCo's bad-acceleration warning or a non-finite state: return 1 at once,
  // nothing else done), its qacc (nv, MuJoCo's order), its active joint limits (limited:
  // njnt flags by MuJoCo joint id), its floor wrenches and counts; then the other substeps,
  // their wrenches summed and the mean taken when `mean` (else the first substep's kept).
  // W (k x 6) is overwritten.
  inline int mujoco_step(const mjModel * m, mjData * d, int substeps, int mean, int floor,
                         const int * foot_of, const double * points, int k, double * W,
                         int * counts, double * qacc, int * limited)
  {
    mj_step(m, d);
    bool finite = d->warning[mjWARN_BADQACC].number == 0;
    for (int i = 0; finite && i < m->nq; ++i)
      finite = std::isfinite(d->qpos[i]);
    for (int i = 0; finite && i < m->nv; ++i)
      finite = std::isfinite(d->qvel[i]);
    if (!finite)
      return 1;
    for (int i = 0; i < 6 * k; ++i)
      W[i] = 0.0;
    floor_wrenches(m, d, floor, foot_of, points, W, counts);
    for (int i = 0; i < m->nv; ++i)
      qacc[i] = d->qacc[i];
    for (int j = 0; j < m->njnt; ++j)
      limited[j] = 0;
    for (int r = 0; r < d->nefc; ++r)
      if (d->efc_type[r] == mjCNSTR_LIMIT_JOINT)
        limited[d->efc_id[r]] = 1;
    int sub[2];
    std::vector<double> w(mean && substeps > 1 ? 6 * k : 0);
    for (int s = 1; s < substeps; ++s)
    {
      mj_step(m, d);
      if (mean)
      {
        std::fill(w.begin(), w.end(), 0.0);
        floor_wrenches(m, d, floor, foot_of, points, w.data(), sub);
        for (int i = 0; i < 6 * k; ++i)
          W[i] += w[i];
      }
    }
    if (mean)
      for (int i = 0; i < 6 * k; ++i)
        W[i] /= substeps;
    return 0;
  }
} // namespace sf
