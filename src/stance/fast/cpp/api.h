// The C ABI of stance_fast: plain structs of numbers and pointers to row-major float64 /
// int32 arrays. Mirrored field by field by the ctypes structures in stance/fast/_abi.py;
// sf_layout() reports every field's offset and size, and a test compares them with the
// ctypes side. Change SF_ABI_VERSION with any change here: the library reports it
// (sf_version) and stance.fast.library refuses a library of another version.
#pragma once

#define SF_ABI_VERSION 18

extern "C" {

struct SfModelSpec
{
  int njoints;                   // joints after the universe, root first
  const int * type;              // (njoints,) 0 free flyer, 1..3 RX..RZ, 4..6 PX..PZ
  const int * parent;            // (njoints,) Pinocchio parent joint id
  const double * placement;      // (njoints, 12) joint placement: R row-major, p
  const double * inertia;        // (njoints, 13) mass, lever (3), inertia about the COM (9)
  const double * armature;       // (nv,)
  const double * gravity;        // (3,) [m/s^2]
  int nframes;                   // frames used here (contact frames)
  const int * frame_joint;       // (nframes,)
  const double * frame_placement; // (nframes, 12)
};

struct SfConfig
{
  int nfeet;                  // k: every foot of the robot, in the log's (contact) order
  const int * contact_frame;  // (k,) index into the spec's frames
  const double * target;      // (k, 12) where each foot stands at t = 0 on the floor plane
  const double * bg_kp;       // (6,) Baumgarte position gains [1/s^2]
  const double * bg_kd;       // (6,) [1/s]
  const double * damping;     // (nv,) diagonal of D, 0 on the base [N m s/rad]
  double dt;                  // [s]
  double control_dt;          // [s]
  int n_steps;                // steps; N = n_steps + 1 logged rows
  int every;                  // integration steps per control period
  const int * ctrl_order;     // (k,) the controller's feet order (reference first), contact indices
  const int * leg_v;          // (k, 6) leg joint indices in v
  const double * x0;          // (k, 6) initial foot pose relative to the torso (position, rpy)
  double kp, kd, arm_kp, arm_kd, dls_threshold, dls_max_damping;
  int n_other;                // joints outside the legs (arms)
  const int * other_joints;   // (n_other,) joint indices (0-based, paper order)
  int law;                    // 0 the paper's eq. (12), 1 inverse dynamics
  const double * hhat;        // (n,) eq. (12) diagonal [kg m^2]
  double base_weight;         // inverse dynamics: weight of the base acceleration
  double damping_step;        // [s] inverse dynamics: the implicit friction's step (0: none)
  int use_load;               // inverse dynamics: 1 the wrenches follow the load shares
  const int * load_start;     // (k + 1,) foot i's breakpoints: load_start[i] .. [i + 1] - 1
  const double * load_t;      // breakpoint times [s]
  const double * load_share;  // breakpoint shares
  int n_profiles;             // eq. (5) profiles of the plan, each on one axis
  const int * profile_owner;  // (n_profiles,) 0 the torso, 1 + i foot i's own motion
  const int * profile_kind;   // 0 ramp, 1 swing
  const int * profile_axis;   // 0..5: x, y, z, roll, pitch, yaw
  const double * profile_d;   // [m | rad]
  const double * profile_tf;  // [s]
  const double * profile_t0;  // [s]
  const int * foot_moves;     // (k,) 1 where the foot has its own motion
  int n_phases;               // the contact schedule
  const int * phase_active;   // (n_phases, k) 1 where the foot is on the floor
  int initial_phase;          // the phase at t = 0
  int n_switches;
  const int * switch_step;    // (n_switches,) the steps where the phase changes, increasing
  const int * switch_phase;   // (n_switches,) the phase from that step
  double floor_z;             // [m]
  const int * hip_joint;      // (k,) Pinocchio joint ids
  const int * ankle_joint;    // (k,)
  const double * torso_start; // (3,)
  double max_contact_error;   // [m | rad]
  const int * sole_joint;     // (k,) Pinocchio joint id carrying each sole
  const double * sole_corners; // (k, 4, 3) sole corners in that joint's frame [m]
  const double * corners0;    // (k, 4, 2) world x, y of the corners at t = 0 [m]
  const double * lower;       // (n,) joint limits [rad | m]
  const double * upper;       // (n,)
  double limit_dt;            // [s] the joint reference keeps its legs inside the limits
                              // over one such step (<= 0: no limits), see _respect_limits
  const double * other_q0;    // (n_other,) the arms' PD targets: their start angles [rad]
  int joint_limits;           // 1: the dynamics hold joints at lower/upper (stance.joint_limits)
  // A walk's world references (stance.walk.references.WalkReferences), sampled at each step
  // where the law or the joint reference runs (t = s dt); they replace the profiles above.
  int n_ref_rows;             // 0: none (the plan is made of profiles)
  const int * ref_row;        // (n_steps + 1,) the row of step s, -1 where nothing runs
  const double * ref_rel;     // (n_ref_rows, k, 18) each foot relative to the torso: its
                              // pose, rate, acceleration (WalkReferences.relative)
  const double * ref_world;   // (n_ref_rows, k, 12) each foot's contact frame in the world:
                              // p, p_dot, p_ddot, yaw, its rate and acceleration (world_foot;
                              // NaN where the foot is on the floor)
  const double * ref_com;     // (n_ref_rows, 9) the CoM: c, c_dot, c_ddot (WalkReferences.com)
  // A push on the torso ([push]): the force on the base body's centre of mass (world
  // axes) during steps push_start .. push_end - 1 (none where they are equal)
  const double * push_force;  // (3,) [N]
  int push_start, push_end;
};

// The QP law (stance.control.qp.QPLaw: QPSettings and QPWeights), for a run whose SfConfig
// has law 2; set by sf_qp_configure after sf_new. Feet in contact order (k of them).
struct SfQPConfig
{
  int objective;                  // 0 "task" (the weighted tasks), 1 "joint"
  double w_torso_horizontal;      // the reference foot's x, y relative to the torso
  double w_torso_height;          // its z
  double w_torso_orientation;
  double w_swing_foot;
  double w_com;                   // the CoM's horizontal task (a plan with world references)
  double w_arms;
  double w_posture;
  double w_internal_forces;       // [1/N^2]
  double period;                  // [s] the control period T the bounds hold over
  double friction;                // the floor's mu (the pyramid takes mu / sqrt 2)
  double weight;                  // [N] the robot's weight
  const double * torque_limits;   // (n,) [N m]
  const double * velocity_limits; // (n,) [rad/s]
  double damping_step;            // [s] the implicit friction's step (0: none)
  const double * emf;             // (n,) [N m s/rad] the servos' back-EMF K_emf the torque
                                  // rows add at v + damping_step a (QPSettings.emf; 0: none)
  double min_normal_force;        // [fraction of the weight] per foot, times its share
  double cop_margin;              // [fraction of the sole's half-sizes]
  double limit_deceleration;      // [rad/s^2]
  double reach_margin;            // [fraction of the reach]
  double reach_deceleration;      // [m/s^2]
  double posture_kp, posture_kd;  // [1/s^2], [1/s]
  double eps;                     // proxsuite's eps_abs (eps_rel 0)
  int max_iter;                   // proxsuite's max_iter
  double rho, mu_eq;              // proxsuite's default_rho, default_mu_eq of the first
                                  // solve (QPSettings.rho, mu_eq; see cpp/qp.hpp solve)
  const double * q_posture;       // (n,) the legs' posture targets [rad] (the start angles)
  const double * sole_size;       // (k, 2) x, y extent of each sole [m]
  const double * sole_placement;  // (k, 12) each sole frame in its sole_joint's frame
  int n_reach;                    // the reach rows, in QPLaw.geoms order
  const int * reach_hip;          // (n_reach,) Pinocchio joint ids
  const int * reach_ankle;        // (n_reach,)
  const double * reach;           // (n_reach,) hip-to-ankle reach [m]
};

struct SfLog // the rows of the RunLog the loop makes (the Recorder's post-pass adds the rest)
{
  double *t, *q, *v, *q_paper, *tau, *wrenches, *zmp, *zmp_margin, *com;
  double *torso_pos, *torso_rpy, *torso_ref, *foot_err, *contact_err, *contact_vel;
  double *sigma_min, *damping, *joint_ref, *leg_extension, *ref_sigma_min;
  double *sole_height, *sole_slip; // (N, k, 4) corner heights above the floor, (N, k) slip [m]
  double *phase, *contact_active, *impulse; // (N,), (N, k), (N, k, 6) the schedule's
  double *tick_sigma, *tick_ext; // (N, k) kinematic-reference tick at row k, NaN if none
  double *tick_limit;            // (N, n) 1 where the reference sits on a joint limit
  double *limit_active;          // (N, n) 1 where the dynamics hold the joint at a limit
  double *law_status, *law_active; // (N,) the QP law's last tick: 1 fell back; bounds on
                                   // their limit (-1 after a fallback); 0 for other laws
  double *plan_tau, *plan_v; // (N, n) the QP law's joint torques and the robot's joint rates
                             // at the reference's tick i - 1, at row i (row 0: the first
                             // solve's, at t = 0); the servos' feedforward (NaN: none)
};

struct SfResult
{
  int status;   // Status
  int rows;     // logged rows
  int step;     // step index where the run stopped (status != OK)
  double value; // pitch [rad] (kinematics), max |e_c| (contact error)
};

struct SfDynamics // the active feet only, in contact order (m = 6 x their number)
{
  double * a;           // (nv,)
  double * wrenches;    // (m,)
  double * contact_acc; // (m,)
  double * uc;          // (m,)
  double * ec;          // (m,)
  double * vc;          // (m,)
  double kkt_rcond;     // Eigen's 1-norm reciprocal condition estimate of the Schur complement
  int rank_deficient;
  double * limit_active;  // (n,) 1 where the joint was held at a limit during the step
  double * impulse_after; // (m,) the floor's impulse of a joint stopping at a limit at the
                          // end of the step (contact order), 0 when none
  int stopped;            // 1 when a joint stopped at a limit at the end of the step
};

struct SfFoot
{
  double x[6], x_ref[6], error[6], u_x[6], u_q[6];
  double sigma_min, damping;
};

struct SfQPTick // what one tick of the QP law found (sf_qp_law)
{
  double * a;        // (nv,) the planned accelerations
  double * wrenches; // (m,) the planned wrenches, active feet in contact order
  int status;        // 0 solved, 1 fell back to the equalities' solution
  int active;        // inequalities on their bound (rows and box), -1 after a fallback
  int n_x, n_eq, n_in; // the QP's size: variables, equalities, inequality rows
  int iterations;    // proxsuite's
  int solver_status; // proxsuite's QPSolverOutput (0 PROXQP_SOLVED)
  int resolves;      // the law's ticks solved again at proxsuite's defaults since its start
};


// The servos of a run on them (stance.servo.ServoParams and what they hold): the library's
// loops read the goals and write the saturation as they go; the caller keeps the arrays
// alive. N = n_steps + 1 rows, n joints.
struct SfServos
{
  double resolution;          // [rad/tick]
  double margin, slope;       // [tick] the compliance margin and representative slope
  double punch, torque_limit; // [-] fractions of the stall torque
  double stall_torque;        // [N m]
  double backlash;            // [rad] the gears' play (0: none)
  double no_load_speed;       // [rad/s]
  double friction;            // [N m] the gearbox friction the loop applies (0: the engine's)
  const double * inertia;     // (n,) [kg m^2] its cap: stop the joint within a step, no more
  const double * emf;         // (n,) K_emf [N m s/rad]: the logged torque is drive - K_emf v
  const double * setpoint0;   // (n,) the servos' set-points at t = 0 [rad]
  const double * goal;        // (N, n) the goal each servo holds at row s [rad]
  const double * speed;       // (N, n) its Moving Speed [rad/s] (inf: none)
  double * saturated;         // (N, n) out: 1 where the drive is at its saturation
};

// A MuJoCo run in one loop (sf_mujoco_loop_new, cpp/mujoco_loop.hpp): MuJoCo's side, and
// either the servos (goals made in Python, as stance.run.goal_stream.GoalStream.at gives
// them) or the law's torques and its joint reference. The arrays are read during the run,
// not copied: the caller keeps them alive.
struct SfMujocoLoop
{
  int torque;                 // 1: the law's torques (torque actuation), 0: the servos
  int substeps;               // mj_step calls a log step
  int mean;                   // 1: the floor wrench is the substeps' mean, 0: the first's
  int floor;                  // the floor's geom id
  int base_body;              // the free joint's body (a push acts at its centre of mass)
  const int * foot_of;        // (ngeom,) the foot (contact order) of each sole geom, -1
  const int * perm;           // (n,) description index of MuJoCo's k-th joint (qpos 7 + k)
  const int * joint_of;       // (njnt,) description index of MuJoCo joint id, -1: the free one
  const int * pushing;        // (N,) 1 where the push acts during step s
  const double * push;        // (3,) [N] world axes
  const double * q_ref0;      // (nq,) torques: the joint reference's start (the setup's q0)
  const double * q_before;    // (nq,) torques: the state before the contacts settled (the
                              // law ran there first), null where they did not
  const SfServos * servos;    // the servos (null under torques)
};

} // extern "C"
