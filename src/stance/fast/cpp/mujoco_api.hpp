// The C functions of the MuJoCo side (stance.fast.mujoco_step, stance.fast.mujoco_loop),
// on the Python binding's own mjModel / mjData by address; included once, by
// stance_fast.cpp (one translation unit), after its helpers.
#pragma once

#include "api.h"
#include "mujoco_loop.hpp"
#include "mujoco_step.hpp"

extern "C" {

// One log step of stance.engines.mujoco.MujocoEngine on MuJoCo's own model and data (the
// Python binding's, by address) after qfrc_applied is set: see cpp/mujoco_step.hpp.
// 0, or 1 when the first substep failed (the state is then the failed substep's).
int sf_mujoco_step(const void * m, void * d, int substeps, int mean, int floor,
                   const int * foot_of, const double * points, int k, double * W, int * counts,
                   double * qacc, int * limited)
{
  return sf::mujoco_step(static_cast<const mjModel *>(m), static_cast<mjData *>(d), substeps,
                         mean, floor, foot_of, points, k, W, counts, qacc, limited);
}

// A MuJoCo run in one loop (cpp/mujoco_loop.hpp) on the run of handle h (its
// controller, schedule and log row) and MuJoCo's model and data (the binding's, by
// address; the state settled, at t = 0), writing rows into `log`; the config's arrays are
// read as the run goes. Returns the run's handle, null if the model is not the robot's.
void * sf_mujoco_loop_new(void * h, const void * m, void * d, const SfMujocoLoop * config,
                           const SfLog * log)
{
  try
  {
    return new sf::MujocoLoop(*static_cast<Sim *>(h), static_cast<const mjModel *>(m),
                                  static_cast<mjData *>(d), *config, *log);
  }
  catch (...)
  {
    return nullptr;
  }
}

// Rows up to `to` (exclusive) of the run r: res.status OK while it goes on (res.rows the
// rows logged, res.step the last step taken), MUJOCO_FAILED (no row for res.step), FELL
// (after its row), or a kinematics status.
int sf_mujoco_loop_run(void * r, int to, SfResult * res)
{
  try
  {
    static_cast<sf::MujocoLoop *>(r)->run(to, *res);
  }
  catch (const sf::KinematicsFailure & e)
  {
    return fail(e, res);
  }
  return res->status;
}

// The most sole-floor contacts a substep of the run found (the summary's).
int sf_mujoco_loop_sole_contacts(const void * r)
{
  return static_cast<const sf::MujocoLoop *>(r)->sole_max;
}

void sf_mujoco_loop_free(void * r)
{
  delete static_cast<sf::MujocoLoop *>(r);
}

} // extern "C"
