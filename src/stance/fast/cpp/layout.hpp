// The layout of every struct of api.h, for the test that compares it with the ctypes
// mirror (stance/fast/_abi.py): per struct its size and, per field in declaration order,
// its name, offset and size.
#pragma once

#include <cstddef>
#include <vector>

#include "api.h"

namespace sf
{
  struct FieldLayout
  {
    const char * name;
    std::size_t offset, size;
  };

  struct StructLayout
  {
    const char * name;
    std::size_t size;
    std::vector<FieldLayout> fields;
  };

#define SF_F(S, f) FieldLayout{#f, offsetof(S, f), sizeof(((S *)nullptr)->f)}

  inline const std::vector<StructLayout> & layouts()
  {
    static const std::vector<StructLayout> all = {
      {"SfModelSpec", sizeof(SfModelSpec),
       {SF_F(SfModelSpec, njoints), SF_F(SfModelSpec, type), SF_F(SfModelSpec, parent),
        SF_F(SfModelSpec, placement), SF_F(SfModelSpec, inertia), SF_F(SfModelSpec, armature),
        SF_F(SfModelSpec, gravity), SF_F(SfModelSpec, nframes), SF_F(SfModelSpec, frame_joint),
        SF_F(SfModelSpec, frame_placement)}},
      {"SfConfig", sizeof(SfConfig),
       {SF_F(SfConfig, nfeet), SF_F(SfConfig, contact_frame), SF_F(SfConfig, target),
        SF_F(SfConfig, bg_kp), SF_F(SfConfig, bg_kd), SF_F(SfConfig, damping),
        SF_F(SfConfig, dt), SF_F(SfConfig, control_dt), SF_F(SfConfig, n_steps),
        SF_F(SfConfig, every), SF_F(SfConfig, ctrl_order), SF_F(SfConfig, leg_v),
        SF_F(SfConfig, x0), SF_F(SfConfig, kp), SF_F(SfConfig, kd), SF_F(SfConfig, arm_kp),
        SF_F(SfConfig, arm_kd), SF_F(SfConfig, dls_threshold), SF_F(SfConfig, dls_max_damping),
        SF_F(SfConfig, n_other), SF_F(SfConfig, other_joints), SF_F(SfConfig, law),
        SF_F(SfConfig, hhat), SF_F(SfConfig, base_weight), SF_F(SfConfig, damping_step),
        SF_F(SfConfig, use_load), SF_F(SfConfig, load_start), SF_F(SfConfig, load_t),
        SF_F(SfConfig, load_share), SF_F(SfConfig, n_profiles), SF_F(SfConfig, profile_owner),
        SF_F(SfConfig, profile_kind), SF_F(SfConfig, profile_axis), SF_F(SfConfig, profile_d),
        SF_F(SfConfig, profile_tf), SF_F(SfConfig, profile_t0), SF_F(SfConfig, foot_moves),
        SF_F(SfConfig, n_phases), SF_F(SfConfig, phase_active), SF_F(SfConfig, initial_phase),
        SF_F(SfConfig, n_switches), SF_F(SfConfig, switch_step), SF_F(SfConfig, switch_phase),
        SF_F(SfConfig, floor_z), SF_F(SfConfig, hip_joint), SF_F(SfConfig, ankle_joint),
        SF_F(SfConfig, torso_start), SF_F(SfConfig, max_contact_error),
        SF_F(SfConfig, sole_joint), SF_F(SfConfig, sole_corners), SF_F(SfConfig, corners0),
        SF_F(SfConfig, lower), SF_F(SfConfig, upper), SF_F(SfConfig, limit_dt),
        SF_F(SfConfig, other_q0), SF_F(SfConfig, joint_limits),
        SF_F(SfConfig, n_ref_rows), SF_F(SfConfig, ref_row), SF_F(SfConfig, ref_rel),
        SF_F(SfConfig, ref_world), SF_F(SfConfig, ref_com), SF_F(SfConfig, push_force),
        SF_F(SfConfig, push_start), SF_F(SfConfig, push_end)}},
      {"SfLog", sizeof(SfLog),
       {SF_F(SfLog, t), SF_F(SfLog, q), SF_F(SfLog, v), SF_F(SfLog, q_paper), SF_F(SfLog, tau),
        SF_F(SfLog, wrenches), SF_F(SfLog, zmp),
        SF_F(SfLog, zmp_margin), SF_F(SfLog, com), SF_F(SfLog, torso_pos),
        SF_F(SfLog, torso_rpy), SF_F(SfLog, torso_ref), SF_F(SfLog, foot_err),
        SF_F(SfLog, contact_err), SF_F(SfLog, contact_vel), SF_F(SfLog, sigma_min),
        SF_F(SfLog, damping), SF_F(SfLog, joint_ref), SF_F(SfLog, leg_extension),
        SF_F(SfLog, ref_sigma_min), SF_F(SfLog, sole_height), SF_F(SfLog, sole_slip),
        SF_F(SfLog, phase), SF_F(SfLog, contact_active), SF_F(SfLog, impulse),
        SF_F(SfLog, tick_sigma), SF_F(SfLog, tick_ext), SF_F(SfLog, tick_limit),
        SF_F(SfLog, limit_active), SF_F(SfLog, law_status), SF_F(SfLog, law_active),
        SF_F(SfLog, plan_tau), SF_F(SfLog, plan_v)}},
      {"SfResult", sizeof(SfResult),
       {SF_F(SfResult, status), SF_F(SfResult, rows), SF_F(SfResult, step),
        SF_F(SfResult, value)}},
      {"SfDynamics", sizeof(SfDynamics),
       {SF_F(SfDynamics, a), SF_F(SfDynamics, wrenches), SF_F(SfDynamics, contact_acc),
        SF_F(SfDynamics, uc), SF_F(SfDynamics, ec), SF_F(SfDynamics, vc),
        SF_F(SfDynamics, kkt_rcond), SF_F(SfDynamics, rank_deficient),
        SF_F(SfDynamics, limit_active), SF_F(SfDynamics, impulse_after),
        SF_F(SfDynamics, stopped)}},
      {"SfFoot", sizeof(SfFoot),
       {SF_F(SfFoot, x), SF_F(SfFoot, x_ref), SF_F(SfFoot, error), SF_F(SfFoot, u_x),
        SF_F(SfFoot, u_q), SF_F(SfFoot, sigma_min), SF_F(SfFoot, damping)}},
      {"SfQPConfig", sizeof(SfQPConfig),
       {SF_F(SfQPConfig, objective), SF_F(SfQPConfig, w_torso_horizontal),
        SF_F(SfQPConfig, w_torso_height), SF_F(SfQPConfig, w_torso_orientation),
        SF_F(SfQPConfig, w_swing_foot), SF_F(SfQPConfig, w_com), SF_F(SfQPConfig, w_arms),
        SF_F(SfQPConfig, w_posture),
        SF_F(SfQPConfig, w_internal_forces), SF_F(SfQPConfig, period),
        SF_F(SfQPConfig, friction), SF_F(SfQPConfig, weight), SF_F(SfQPConfig, torque_limits),
        SF_F(SfQPConfig, velocity_limits), SF_F(SfQPConfig, damping_step),
        SF_F(SfQPConfig, emf),
        SF_F(SfQPConfig, min_normal_force), SF_F(SfQPConfig, cop_margin),
        SF_F(SfQPConfig, limit_deceleration), SF_F(SfQPConfig, reach_margin),
        SF_F(SfQPConfig, reach_deceleration), SF_F(SfQPConfig, posture_kp),
        SF_F(SfQPConfig, posture_kd), SF_F(SfQPConfig, eps), SF_F(SfQPConfig, max_iter),
        SF_F(SfQPConfig, rho), SF_F(SfQPConfig, mu_eq),
        SF_F(SfQPConfig, q_posture), SF_F(SfQPConfig, sole_size),
        SF_F(SfQPConfig, sole_placement), SF_F(SfQPConfig, n_reach),
        SF_F(SfQPConfig, reach_hip), SF_F(SfQPConfig, reach_ankle), SF_F(SfQPConfig, reach)}},
      {"SfQPTick", sizeof(SfQPTick),
       {SF_F(SfQPTick, a), SF_F(SfQPTick, wrenches), SF_F(SfQPTick, status),
        SF_F(SfQPTick, active), SF_F(SfQPTick, n_x), SF_F(SfQPTick, n_eq),
        SF_F(SfQPTick, n_in), SF_F(SfQPTick, iterations), SF_F(SfQPTick, solver_status),
        SF_F(SfQPTick, resolves)}},
      {"SfServos", sizeof(SfServos),
       {SF_F(SfServos, resolution), SF_F(SfServos, margin), SF_F(SfServos, slope),
        SF_F(SfServos, punch), SF_F(SfServos, torque_limit),
        SF_F(SfServos, stall_torque), SF_F(SfServos, backlash),
        SF_F(SfServos, no_load_speed), SF_F(SfServos, friction), SF_F(SfServos, inertia),
        SF_F(SfServos, emf), SF_F(SfServos, setpoint0), SF_F(SfServos, goal),
        SF_F(SfServos, speed), SF_F(SfServos, saturated)}},
      {"SfMujocoLoop", sizeof(SfMujocoLoop),
       {SF_F(SfMujocoLoop, torque), SF_F(SfMujocoLoop, substeps),
        SF_F(SfMujocoLoop, mean), SF_F(SfMujocoLoop, floor),
        SF_F(SfMujocoLoop, base_body), SF_F(SfMujocoLoop, foot_of),
        SF_F(SfMujocoLoop, perm), SF_F(SfMujocoLoop, joint_of),
        SF_F(SfMujocoLoop, pushing), SF_F(SfMujocoLoop, push),
        SF_F(SfMujocoLoop, q_ref0), SF_F(SfMujocoLoop, q_before),
        SF_F(SfMujocoLoop, servos)}},
    };
    return all;
  }

#undef SF_F

  // A field list that does not reach the end of its struct (a field added to api.h but
  // not here) is reported as a gap by the layout test: the last field's end plus padding
  // must be the struct's size, and each field must start where the previous one ended
  // (up to alignment).
} // namespace sf
