// The whole-body QP law of stance.control.qp.QPLaw (issue 12), operation for operation, on
// the controller's command (its tasks' targets) and the dynamics' terms at (q, v): one QP
// over x = (a, z) each tick, solved by proxsuite's dense solver (the same settings, the
// object kept between ticks and made anew when the QP's size changes, as the Python keeps
// its own), then
//
//   F = P (H_b a + h_b) + N z,   tau_j = H_j a + h_j + dt D_j a - Jc_j^T F.
//
// P is the share-weighted pseudo-inverse of Jc_b^T, N an orthonormal basis of its null space
// (from a QR of Jc_b here, an SVD in Python: another basis of the same space; the cost
// ||z||^2 is the same in any orthonormal one, so F, a and tau are the same). Equalities:
// the contacts' Baumgarte rows. Inequalities, in the Python's order: each active foot's
// wrench cone (the pyramid mu / sqrt 2, the CoP margin, the minimum normal force), the
// torque limits, the legs' reach rows; box: the joints' viability and speed bounds
// (stance.control.bounds). A failed solve falls back to the equalities' solution.
// With a plan's world references (a walk's, sampled in Python: WorldRefs), a swinging foot
// tracks its contact frame in the world and the CoM its planned horizontal path.
#pragma once

#include <proxsuite/proxqp/dense/dense.hpp>

#include <Eigen/QR>
#include <Eigen/SVD>

#include <memory>

#include "api.h"
#include "controller.hpp"
#include "dynamics.hpp"
#include "trajectory.hpp"
#include "world_tasks.hpp"
#include "wrench_cone.hpp"

namespace sf
{
  // stance.control.bounds.viable_upper: the largest acceleration after which a deceleration
  // A can still stop x before x_max, over a semi-implicit step T.
  inline double viable_upper(double x, double v, double x_max, double A, double T)
  {
    const double room = std::max(x_max - x, 0.0);
    return (-(v + A * T) + std::sqrt((A * A) * (T * T) + 2 * A * room)) / T;
  }

  // np.isclose(a, b, atol=atol) (rtol 1e-5 of |b|; an infinite b only equals itself).
  inline bool isclose(double a, double b, double atol)
  {
    if (!std::isfinite(b))
      return a == b;
    return std::abs(a - b) <= atol + 1e-5 * std::abs(b);
  }

  struct QPConfig // SfQPConfig, copied
  {
    int objective;
    double w_horizontal, w_height, w_orientation, w_swing, w_com, w_arms, w_posture, w_internal;
    double period, friction, weight, damping_step, min_normal_force, cop_margin;
    double limit_dec, reach_margin, reach_dec, posture_kp, posture_kd, eps;
    int max_iter;
    double rho, mu_eq; // the first solve's proximal parameters (QPSettings.rho, mu_eq)
    Vec tau_max, v_max, emf, q_posture;
    std::vector<Mat17x6> U;            // per foot: its sole's cone, shrunk by the margin
    std::vector<pin::SE3> sole;        // per foot: the sole frame in its joint's frame
    std::vector<pin::JointIndex> hip, ankle;
    std::vector<double> reach;

    QPConfig(const SfQPConfig & c, int k, int n)
    : objective(c.objective)
    , w_horizontal(c.w_torso_horizontal), w_height(c.w_torso_height)
    , w_orientation(c.w_torso_orientation), w_swing(c.w_swing_foot), w_com(c.w_com)
    , w_arms(c.w_arms)
    , w_posture(c.w_posture), w_internal(c.w_internal_forces)
    , period(c.period), friction(c.friction), weight(c.weight), damping_step(c.damping_step)
    , min_normal_force(c.min_normal_force), cop_margin(c.cop_margin)
    , limit_dec(c.limit_deceleration), reach_margin(c.reach_margin)
    , reach_dec(c.reach_deceleration), posture_kp(c.posture_kp), posture_kd(c.posture_kd)
    , eps(c.eps), max_iter(c.max_iter), rho(c.rho), mu_eq(c.mu_eq)
    , tau_max(Eigen::Map<const Vec>(c.torque_limits, n))
    , v_max(Eigen::Map<const Vec>(c.velocity_limits, n))
    , emf(Eigen::Map<const Vec>(c.emf, n))
    , q_posture(Eigen::Map<const Vec>(c.q_posture, n))
    {
      if (objective != 0 && objective != 1)
        throw std::invalid_argument("objective");
      const double mu = friction / std::sqrt(2.0);
      for (int i = 0; i < k; ++i)
      {
        const double X = 0.5 * (1 - cop_margin) * c.sole_size[2 * i];
        const double Y = 0.5 * (1 - cop_margin) * c.sole_size[2 * i + 1];
        U.push_back(face_matrix(X, Y, mu));
        sole.push_back(se3_from(c.sole_placement + 12 * i));
      }
      for (int r = 0; r < c.n_reach; ++r)
      {
        hip.push_back((pin::JointIndex)c.reach_hip[r]);
        ankle.push_back((pin::JointIndex)c.reach_ankle[r]);
        reach.push_back(c.reach[r]);
      }
    }
  };

  struct QPLaw
  {
    typedef proxsuite::proxqp::dense::QP<double> Solver;
    // proxsuite's dense matrices are row-major: H, A, C passed as they are, not copied
    typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> RMat;
    QPConfig cfg;
    std::vector<pin::JointIndex> sole_joint; // per foot
    // the last tick: QP min 1/2 x'Hq x + g'x, A x = b, l <= C x <= u, lb <= x <= ub
    Mat H, G, N, P, AJ, Jj, K;
    RMat Hq, A, C;
    Eigen::HouseholderQR<Mat> qr;                     // of Jb, kept: no allocation a tick
    Eigen::HouseholderQR<Eigen::Matrix<double, 12, 6>> qr2; // two feet: fixed sizes
    Mat6x J6h, J6a, Jw;
    std::vector<int> all_cols; // 0 .. nv - 1: a task on every acceleration
    ComTask com;               // a walk's CoM task (world_tasks.hpp)
    Vec h, g, b, l, u, lb, ub, f0, x, F, rhs, alpha, cx, post, kkt;
    int nz, status, active, iterations, solver_status;
    int resolves; // the ticks solved again at proxsuite's defaults (solve)
    std::unique_ptr<Solver> qp;
    int shape[3];

    // sole_joint: per foot, the joint carrying its sole (SfConfig.sole_joint).
    QPLaw(const SfQPConfig & c, const std::vector<pin::JointIndex> & sole_joint_, int nv)
    : cfg(c, (int)sole_joint_.size(), nv - 6)
    , sole_joint(sole_joint_)
    , nz(0), status(0), active(0), iterations(0), solver_status(-1), resolves(0)
    , shape{-1, -1, -1}
    {
      J6h = J6a = Jw = Mat6x::Zero(6, nv);
      for (int j = 0; j < nv; ++j)
        all_cols.push_back(j);
    }

    // A new run: the solver is made anew at the next tick (a new QPLaw in Python).
    void reset()
    {
      qp.reset();
      shape[0] = shape[1] = shape[2] = -1;
      status = active = iterations = resolves = 0;
      solver_status = -1;
    }

    // QPLaw._shares: the active feet's load shares, false when they are all equal (and > 0)
    // or not used.
    bool shares(double t, const Dynamics & dyn, const std::vector<LoadShare> * load)
    {
      const int na = (int)dyn.act.size();
      alpha.setOnes(na);
      if (load == nullptr)
        return false;
      for (int j = 0; j < na; ++j)
        alpha[j] = (*load)[dyn.act[j]].at(t);
      bool equal = alpha[0] > 0;
      for (int j = 1; j < na; ++j)
        equal = equal && alpha[j] == alpha[0];
      if (equal)
        alpha.setOnes();
      return !equal;
    }

    // _wrench_maps: P (m, 6) with Jb^T P = I (share-weighted minimum norm) and N (m, nz).
    void wrench_maps(const Dynamics & dyn, bool weighted)
    {
      const int m = dyn.m;
      AJ = dyn.Jc.leftCols<6>();
      for (int r = 0; r < m; ++r)
        AJ.row(r) *= alpha[r / 6];
      const Mat6 S = dyn.Jc.leftCols<6>().transpose() * AJ;
      P = AJ * S.partialPivLu().inverse();
      bool none = m == 6;
      for (int j = 0; j < alpha.size() && weighted; ++j)
        none = none || alpha[j] < 1e-6;
      if (none)
      {
        N.resize(m, 0);
        return;
      }
      // N: the last m - 6 columns of Q, Q applied to them of the identity (the same basis as
      // the whole Q's columns; fixed sizes for two feet, 1.4 us where the dynamic is 3.3)
      if (m == 12)
      {
        qr2.compute(dyn.Jc.leftCols<6>());
        N = qr2.householderQ() * Eigen::Matrix<double, 12, 12>::Identity().rightCols<6>();
        return;
      }
      qr.compute(dyn.Jc.leftCols<6>());
      N = qr.householderQ() * Mat::Identity(m, m).rightCols(m - 6);
    }

    // Add sum_i w_i ((J a)_i - target_i)^2 on the columns `cols` of a.
    template<typename MJ, typename VT, typename VW>
    void task(const int * cols, int nc, const MJ & J, const VT & target, const VW & w)
    {
      for (int i = 0; i < nc; ++i)
      {
        for (int j = 0; j < nc; ++j)
        {
          double s = 0.0;
          for (int r = 0; r < J.rows(); ++r)
            s += J(r, i) * w[r] * J(r, j);
          Hq(cols[i], cols[j]) += s;
        }
        double s = 0.0;
        for (int r = 0; r < J.rows(); ++r)
          s += J(r, i) * w[r] * target[r];
        g[cols[i]] -= s;
      }
    }

    // QPLaw._tasks: the reference foot's pose relative to the torso (the torso's motion),
    // a swinging foot's (relative, or with world references in the world), the CoM (world
    // references), the arms' PD, the legs' posture.
    void tasks(double t, const Vec & q, const Vec & v, const Command & cmd,
               const Controller & ctrl, const Dynamics & dyn, const std::vector<int> & on)
    {
      int ref = -1;
      for (const int f : ctrl.order)
        if (on[f])
        {
          ref = f;
          break;
        }
      const Vec6 wt = (Vec6() << cfg.w_horizontal, cfg.w_horizontal, cfg.w_height,
                       cfg.w_orientation, cfg.w_orientation, cfg.w_orientation)
                        .finished();
      const Vec6 ws = Vec6::Constant(cfg.w_swing);
      const bool world = ctrl.world.on();
      for (const int f : ctrl.order)
      {
        if (f != ref && on[f])
          continue;
        if (f != ref && world)
        {
          const Vec6 target = world_foot_task(f, t, ctrl, dyn, Jw);
          task(all_cols.data(), dyn.nv, Jw, target, ws);
          continue;
        }
        const Vec6 target = Eigen::Map<const Vec6>(cmd.feet[f].u_x) - ctrl.kin[f].drift;
        task(ctrl.leg_v.data() + 6 * f, 6, ctrl.kin[f].Ja, target, f == ref ? wt : ws);
      }
      if (world && cfg.w_com > 0)
      {
        const Vec2 target = com(t, q, v, ctrl, dyn, Jw);
        task(all_cols.data(), dyn.nv, Jw.topRows<2>(), target, Vec2::Constant(cfg.w_com));
      }
      for (const int j : ctrl.other) // the arms: identity rows
      {
        Hq(6 + j, 6 + j) += cfg.w_arms;
        g[6 + j] -= cfg.w_arms * cmd.u[j];
      }
      for (const int c : ctrl.leg_v) // the posture: identity rows
      {
        const double target =
          cfg.posture_kp * (cfg.q_posture[c - 6] - q[c + 1]) - cfg.posture_kd * v[c];
        Hq(c, c) += cfg.w_posture;
        g[c] -= cfg.w_posture * target;
      }
    }

    // stance.control.bounds.joint_bounds into lb, ub (the joints' entries).
    void joint_bounds(const Vec & q, const Vec & v, const Vec & lower, const Vec & upper)
    {
      const int n = (int)lower.size();
      const double A = cfg.limit_dec, T = cfg.period;
      for (int j = 0; j < n; ++j)
      {
        const double qj = q[7 + j], vj = v[6 + j];
        const double hi_pos = viable_upper(qj, vj, upper[j], A, T);
        const double lo_pos = -viable_upper(-qj, -vj, -lower[j], A, T);
        const double hi_vel = (cfg.v_max[j] - vj) / T, lo_vel = (-cfg.v_max[j] - vj) / T;
        double lo = std::max(lo_pos, lo_vel), hi = std::min(hi_pos, hi_vel);
        if (lo > hi) // keep the position bounds (brake), drop the speed bound
        {
          lo = std::min(lo_pos, hi_pos);
          hi = std::max(lo_pos, hi_pos);
        }
        lb[6 + j] = lo;
        ub[6 + j] = hi;
      }
    }

    // QPLaw._reach_row for reach row r into row `row` of C: d_ddot = C a + offset stays
    // below the viability bound of (1 - reach_margin) reach.
    void reach_row(int r, int row, const Dynamics & dyn)
    {
      const Model & model = dyn.model;
      const Data & data = dyn.data; // at (q, v), a = 0, joint Jacobians
      const pin::JointIndex jh = cfg.hip[r], ja = cfg.ankle[r];
      const Vec3 rv = data.oMi[ja].translation() - data.oMi[jh].translation();
      const double d = rv.norm();
      const Vec3 un = rv / d;
      J6h.setZero();
      J6a.setZero();
      pin::getJointJacobian(model, data, jh, LWA, J6h);
      pin::getJointJacobian(model, data, ja, LWA, J6a);
      const Vec3 vh = pin::getVelocity(model, data, jh, LWA).linear();
      const Vec3 va = pin::getVelocity(model, data, ja, LWA).linear();
      const Vec3 ah = pin::getClassicalAcceleration(model, data, jh, LWA).linear();
      const Vec3 aa = pin::getClassicalAcceleration(model, data, ja, LWA).linear();
      const Vec3 dv = va - vh;
      const double d_dot = un.dot(dv);
      const double offset = un.dot(aa - ah) + (dv.dot(dv) - d_dot * d_dot) / d;
      const int nv = dyn.nv;
      C.row(row).setZero();
      C.row(row).head(nv) = un.transpose() * (J6a.topRows<3>() - J6h.topRows<3>());
      const double d_max = (1.0 - cfg.reach_margin) * cfg.reach[r];
      l[row] = -std::numeric_limits<double>::infinity();
      u[row] = viable_upper(d, d_dot, d_max, cfg.reach_dec, cfg.period) - offset;
    }

    // The QP of QPLaw._build at (q, v): `dyn` holds the terms there (Dynamics::terms).
    void build(double t, const Vec & q, const Vec & v, const Command & cmd,
               const Controller & ctrl, const Dynamics & dyn, const std::vector<int> & on,
               const std::vector<LoadShare> * load)
    {
      const int nv = dyn.nv, n = nv - 6, m = dyn.m, na = (int)dyn.act.size();
      const double inf = std::numeric_limits<double>::infinity();
      H = dyn.data.M.selfadjointView<Eigen::Upper>();
      h = dyn.h + dyn.damping.cwiseProduct(v);
      const bool weighted = shares(t, dyn, load);
      wrench_maps(dyn, weighted);
      nz = (int)N.cols();
      const int nx = nv + nz;
      G.noalias() = P.lazyProduct(H.topRows<6>()); // F = G a + N z + f0 (small: no GEMM)
      f0.noalias() = P * h.head<6>();
      // the cost
      Hq.setZero(nx, nx);
      g.setZero(nx);
      if (cfg.objective == 1)
        for (int j = 0; j < n; ++j)
        {
          Hq(6 + j, 6 + j) += 1.0;
          g[6 + j] -= cmd.u[j];
        }
      else
        tasks(t, q, v, cmd, ctrl, dyn, on);
      for (int j = nv; j < nx; ++j)
        Hq(j, j) += cfg.w_internal;
      for (int j = 0; j < nv; ++j)
        Hq(j, j) += 1e-12;
      // the equalities: the contacts' Baumgarte rows
      A.setZero(m, nx);
      A.leftCols(nv) = dyn.Jc;
      b = -(dyn.kd.cwiseProduct(dyn.vc) + dyn.kp.cwiseProduct(dyn.ec)) - dyn.drift;
      // the inequalities
      const int nr = (int)cfg.reach.size();
      const int nin = 17 * na + n + nr;
      C.resize(nin, nx);
      l.resize(nin);
      u.resize(nin);
      for (int j = 0; j < na; ++j)
      {
        const int i = dyn.act[j];
        const pin::SE3 Mf = dyn.data.oMi[sole_joint[i]] * cfg.sole[i];
        const pin::SE3 & Mc = dyn.data.oMf[dyn.frame[i]];
        const Eigen::Matrix<double, 17, 6> UT =
          cfg.U[i] * to_sole(Mc.translation() - Mf.translation(), Mf.rotation());
        C.block(17 * j, 0, 17, nv).noalias() = UT * G.middleRows<6>(6 * j);
        C.block(17 * j, nv, 17, nz).noalias() = UT.lazyProduct(N.middleRows(6 * j, 6));
        u.segment<17>(17 * j).noalias() = -UT * f0.segment<6>(6 * j);
        u[17 * j] -= cfg.min_normal_force * cfg.weight * alpha[j];
        l.segment<17>(17 * j).setConstant(-inf);
      }
      const int r0 = 17 * na;
      Jj = dyn.Jc.rightCols(n).transpose(); // (n, m)
      auto Ct = C.middleRows(r0, n);
      Ct.leftCols(nv) = H.bottomRows(n);
      for (int j = 0; j < n; ++j)
        Ct(j, 6 + j) += cfg.damping_step * dyn.damping[6 + j];
      // the servo's torque-speed line (QPSettings.emf): + K_emf (v + dt a); 0 adds nothing
      for (int j = 0; j < n; ++j)
        Ct(j, 6 + j) += cfg.damping_step * cfg.emf[j];
      Ct.leftCols(nv).noalias() -= Jj * G;
      Ct.rightCols(nz).noalias() = -Jj * N;
      cx = h.tail(n);
      cx.noalias() -= Jj * f0;
      cx += cfg.emf.cwiseProduct(v.tail(n));
      l.segment(r0, n) = -cfg.tau_max - cx;
      u.segment(r0, n) = cfg.tau_max - cx;
      for (int r = 0; r < nr; ++r)
        reach_row(r, r0 + n + r, dyn);
      lb.setConstant(nx, -inf);
      ub.setConstant(nx, inf);
    }

    // QPLaw._solve: proxsuite's dense QP, made anew when the size changes, else updated
    // (its preconditioner kept, as the Python's update), solved at cfg.rho, cfg.mu_eq with
    // the duality gap within eps; where that is not solved, the problem given again (init
    // or update, as at that tick) and solved at proxsuite's defaults without the gap test
    // (RHO_DEFAULT, MU_EQ_DEFAULT in Python), whose status stands; true when solved to
    // finite x.
    bool solve()
    {
      const int nx = (int)g.size(), neq = (int)b.size(), nin = (int)l.size();
      const bool fresh = !qp || shape[0] != nx || shape[1] != neq || shape[2] != nin;
      if (fresh)
      {
        qp.reset(new Solver(nx, neq, nin, true));
        qp->settings.eps_abs = cfg.eps;
        qp->settings.eps_rel = 0.0;
        qp->settings.max_iter = cfg.max_iter;
        qp->settings.verbose = false;
        shape[0] = nx;
        shape[1] = neq;
        shape[2] = nin;
      }
      const auto give = [&]() {
        if (fresh)
          qp->init(Hq, g, A, b, C, l, u, lb, ub);
        else
          qp->update(Hq, g, A, b, C, l, u, lb, ub);
      };
      using proxsuite::proxqp::QPSolverOutput;
      constexpr double rho_default = 1e-6, mu_eq_default = 1e-3; // proxsuite's
      const bool fast = cfg.rho != rho_default || cfg.mu_eq != mu_eq_default;
      qp->settings.default_rho = cfg.rho;
      qp->settings.default_mu_eq = cfg.mu_eq;
      qp->settings.check_duality_gap = fast; // the gap within eps too (QPSettings.rho)
      qp->settings.eps_duality_gap_abs = cfg.eps;
      qp->settings.eps_duality_gap_rel = 0.0;
      give();
      qp->solve();
      const auto & res = qp->results;
      iterations = (int)res.info.iter;
      if (res.info.status != QPSolverOutput::PROXQP_SOLVED && fast)
      {
        ++resolves;
        qp->settings.default_rho = rho_default;
        qp->settings.default_mu_eq = mu_eq_default;
        qp->settings.check_duality_gap = false;
        give();
        qp->solve();
        iterations += (int)res.info.iter;
      }
      solver_status = (int)res.info.status;
      x = res.x;
      return res.info.status == QPSolverOutput::PROXQP_SOLVED && x.allFinite();
    }

    // _equalities_only: the KKT system's least-squares solution (numpy's lstsq cut-off,
    // eps max(rows, cols) of the largest singular value).
    void equalities_only()
    {
      const int nx = (int)g.size(), ne = (int)b.size();
      K.setZero(nx + ne, nx + ne);
      K.topLeftCorner(nx, nx) = Hq;
      K.topRightCorner(nx, ne) = A.transpose();
      K.bottomLeftCorner(ne, nx) = A;
      kkt.resize(nx + ne);
      kkt << -g, b;
      Eigen::JacobiSVD<Mat> svd(K, Eigen::ComputeThinU | Eigen::ComputeThinV);
      svd.setThreshold(std::numeric_limits<double>::epsilon() * (nx + ne));
      x = svd.solve(kkt).head(nx);
    }

    // _active_rows: the inequalities (rows and box) on a bound at x.
    int active_rows(double tol = 1e-7)
    {
      cx.noalias() = C * x;
      int count = 0;
      for (int r = 0; r < cx.size(); ++r)
      {
        const double atol = tol * (1.0 + std::abs(cx[r]));
        count += isclose(cx[r], u[r], atol) || isclose(cx[r], l[r], atol) ? 1 : 0;
      }
      for (int j = 0; j < x.size(); ++j)
        count += isclose(x[j], ub[j], tol) || isclose(x[j], lb[j], tol) ? 1 : 0;
      return count;
    }

    // The tick (QPLaw.__call__): tau (nv,), base 0; F, x, status, active.
    void tick(double t, const Vec & q, const Vec & v, const Command & cmd,
              const Controller & ctrl, Dynamics & dyn, const std::vector<int> & on,
              const std::vector<LoadShare> * load, Vec & tau)
    {
      const int nv = dyn.nv, n = nv - 6;
      dyn.terms(q, v);
      build(t, q, v, cmd, ctrl, dyn, on, load);
      joint_bounds(q, v, ctrl.lower, ctrl.upper);
      const bool ok = solve();
      if (!ok)
        equalities_only();
      status = ok ? 0 : 1;
      active = ok ? active_rows() : -1;
      F = f0;
      F.noalias() += G * x.head(nv);
      F.noalias() += N * x.tail(nz);
      rhs.noalias() = H * x.head(nv);
      rhs += h + (cfg.damping_step * dyn.damping).cwiseProduct(x.head(nv));
      tau.setZero(nv);
      tau.tail(n) = rhs.tail(n);
      tau.tail(n).noalias() -= Jj * F;
    }
  };
} // namespace sf
