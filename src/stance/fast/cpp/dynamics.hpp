// Constrained dynamics, eq. (1)-(4), on the feet on the floor, the semi-implicit step and
// the touch-down impact: stance.dynamics.solve, stance.integrator.step and
// stance.engines.native.impact, with the same conventions; and the joint limits of
// stance.joint_limits (a joint on a limit is held there by one more constraint row, and
// released when the dynamics pull it back; a joint that reaches a limit stops there,
// inelastically).
//
//   (H + dt D) a = tau - h + Jc^T F + S^T lambda,   Jc a + Jcdot v = u_c = -(Kd v_c + Kp e_c)
//   S a = -kd v_j - kp (q_j - q_lim)   (the held joints' rows, S their selector)
//
// The active feet (`act`, in contact order) carry the first m constraint rows, the held
// joints (`hidx`) the last nh; the buffers are resized when either changes (a phase
// switch, a joint reaching or leaving a limit), never per step.
// H is factorised with Pinocchio's tree-sparse U D U^T instead of a dense LAPACK
// Cholesky, the Schur complement Jc H^-1 Jc^T with a dense LLT: the same solution, a
// different rounding (1e-16 relative).
#pragma once

#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/kinematics.hpp>

#include <Eigen/Cholesky>
#include <Eigen/SVD>

#include "model.hpp"
#include "rotations.hpp"

namespace sf
{
  // stance.dynamics.base_force added to tau (nv): a force f [N] (world axes) at the base
  // body's centre of mass at q, (R^T f, c x R^T f) on the free flyer (its velocity in the
  // base frame), c that centre of mass in the base frame; nothing on the joints.
  inline void add_base_force(const Model & model, const Vec & q, const Vec3 & f, Vec & tau)
  {
    const Mat3 R = Eigen::Quaterniond(q[6], q[3], q[4], q[5]).normalized().toRotationMatrix();
    const Vec3 fb = R.transpose() * f;
    tau.head<3>() += fb;
    tau.segment<3>(3) += model.inertias[1].lever().cross(fb);
  }

  struct Dynamics
  {
    const Model & model;
    Data data;
    int k, nq, nv, m;         // feet, sizes; m = 6 x the active feet
    int M;                    // constraint rows: m + the held joints
    std::vector<pin::FrameIndex> frame; // per foot
    std::vector<pin::SE3> target;       // per foot: where it is welded (while active)
    std::vector<int> act;               // the active feet, contact order
    Vec6 kp6, kd6;
    Vec kp, kd, damping;
    // the last solve: (q, v) terms and the solution
    Mat Jc, Hb;
    MatR Y, DiZ; // row-major: U^-1 runs along rows
    Vec drift, ec, vc, uc, r, F, a, h, zero, Dd, Dinv, DUt;
    MatR Ur; // the unit upper-triangular factor of H + dt D, row-major
    std::vector<int> jtype; // per joint: 0 free flyer, 1..3 RX..RZ, 4..6 PX..PZ
    Mat6x Jf;
    Eigen::LLT<Mat> llt_S;
    Mat S;
    Vec w; // work, (M,)
    double rcond;
    bool deficient;
    // joint limits (stance.joint_limits): off unless `limits`
    bool limits;
    Vec lower, upper;         // (n,) [rad | m]
    double lkp, lkd;          // the held rows' gains: the largest Baumgarte gains
    std::vector<int> held;    // (n,) +1 held on its upper limit, -1 its lower, 0 free
    std::vector<int> arriving; // (n,) joints stopped at a limit by the last step (same signs)
    std::vector<int> hidx;    // the held joints, increasing: constraint rows m .. M - 1
    Vec b;                    // (nv,) tau - h - D v of the last solve

    Dynamics(const Model & md, const SfConfig & c)
    : model(md)
    , data(md)
    , k(c.nfeet)
    , nq(md.nq)
    , nv(md.nv)
    , m(0)
    , damping(Eigen::Map<const Vec>(c.damping, md.nv))
    , limits(c.joint_limits != 0)
    , lower(Eigen::Map<const Vec>(c.lower, md.nv - 6))
    , upper(Eigen::Map<const Vec>(c.upper, md.nv - 6))
    , held(md.nv - 6, 0)
    , arriving(md.nv - 6, 0)
    {
      for (int i = 0; i < k; ++i)
      {
        frame.push_back((pin::FrameIndex)(c.contact_frame[i] + 1));
        target.push_back(se3_from(c.target + 12 * i));
      }
      kp6 = Eigen::Map<const Vec6>(c.bg_kp);
      kd6 = Eigen::Map<const Vec6>(c.bg_kd);
      lkp = kp6.maxCoeff();
      lkd = kd6.maxCoeff();
      b = Vec::Zero(nv);
      Hb = Mat::Zero(6, nv);
      a = h = zero = Dd = Dinv = DUt = Vec::Zero(nv);
      Ur = MatR::Identity(nv, nv);
      jtype.assign(md.njoints, -1);
      const char * names[] = {"JointModelFreeFlyer", "JointModelRX", "JointModelRY",
                              "JointModelRZ", "JointModelPX", "JointModelPY", "JointModelPZ"};
      for (int j = 1; j < md.njoints; ++j)
        for (int t = 0; t < 7; ++t)
          if (md.joints[j].shortname() == names[t])
            jtype[j] = t;
      Jf = Mat6x::Zero(6, nv);
      std::vector<int> all;
      for (int i = 0; i < k; ++i)
        all.push_back(i);
      set_active(all);
    }

    // The feet `feet` (contact order) on the floor: their rows, the buffers resized.
    void set_active(const std::vector<int> & feet)
    {
      act = feet;
      m = 6 * (int)act.size();
      kp.resize(m);
      kd.resize(m);
      for (int i = 0; i < m; ++i)
      {
        kp[i] = kp6[i % 6];
        kd[i] = kd6[i % 6];
      }
      Jc = Mat::Zero(m, nv);
      drift = ec = vc = uc = Vec::Zero(m);
      resize_rows();
    }

    // The constraint rows' buffers for the active feet and the held joints.
    void resize_rows()
    {
      hidx.clear();
      for (int j = 0; j < nv - 6; ++j)
        if (held[j] != 0)
          hidx.push_back(j);
      M = m + (int)hidx.size();
      Y = DiZ = MatR::Zero(nv, 1 + M);
      S = Mat::Zero(M, M);
      r = F = w = Vec::Zero(M);
      llt_S = Eigen::LLT<Mat>(M);
    }

    // No joint on a limit (the start of a run).
    void free_joints()
    {
      std::fill(held.begin(), held.end(), 0);
      std::fill(arriving.begin(), arriving.end(), 0);
      resize_rows();
    }

    // The held joints' columns of the constraint matrix's transpose in Y (unit columns at
    // their v index), after the m contact columns.
    void held_columns()
    {
      const int nh = (int)hidx.size();
      Y.rightCols(nh).setZero();
      for (int r = 0; r < nh; ++r)
        Y(6 + hidx[r], 1 + m + r) = 1.0;
    }

    // contact_terms: Jc, Jcdot v (spatial acceleration at a = 0), v_c, e_c; world axes.
    // Expects data.oMi, data.v, data.a (at a = 0) and data.J at (q, v).
    void contact_terms(const Vec & v)
    {
      pin::updateFramePlacements(model, data);
      for (int j = 0; j < (int)act.size(); ++j)
      {
        const int i = act[j];
        drift.segment<6>(6 * j) = pin::getFrameAcceleration(model, data, frame[i], LWA).toVector();
        Jf.setZero();
        pin::getFrameJacobian(model, data, frame[i], LWA, Jf);
        Jc.middleRows<6>(6 * j) = Jf;
        const pin::SE3 & M = data.oMf[frame[i]];
        ec.segment<3>(6 * j) = M.translation() - target[i].translation();
        ec.segment<3>(6 * j + 3) = pin::log3(Mat3(M.rotation() * target[i].rotation().transpose()));
      }
      vc.noalias() = Jc.lazyProduct(v);
    }

    // Everything at (q, v): placements, velocities, bias accelerations (a = 0), joint
    // Jacobians, H (CRBA with armature, upper triangle) and h = C v + g (RNEA), as
    // stance.dynamics.contact_terms and dynamics_terms compute them. (Pinocchio's combined
    // computeAllTerms pass measured 1.6x slower: it also computes dJ, dAg and energies.)
    void terms(const Vec & q, const Vec & v)
    {
      pin::forwardKinematics(model, data, q, v, zero);
      pin::computeJointJacobians(model, data);
      contact_terms(v);
      pin::crba(model, data, q, pin::Convention::LOCAL);
      bias_forces();
    }

    // h = C v + g (pinocchio::nonLinearEffects) from the forward kinematics already done:
    // RNEA's backward pass on its velocities and a = 0 accelerations, gravity added in each
    // body as R_i^T (-g) (what RNEA's forward pass propagates). 3x cheaper than RNEA.
    void bias_forces()
    {
      const Vec3 minus_g = -model.gravity.linear();
      for (int i = 1; i < model.njoints; ++i)
      {
        pin::Motion a_gf = data.a[i];
        a_gf.linear() += data.oMi[i].rotation().transpose() * minus_g;
        const pin::Inertia & I = model.inertias[i];
        data.h[i] = I * data.v[i];
        data.f[i] = I * a_gf;
        data.f[i] += data.v[i].cross(data.h[i]);
      }
      for (int i = model.njoints - 1; i > 0; --i)
      {
        const int iv = model.idx_vs[i];
        const int t = jtype[i];
        if (t == 0)
          h.segment<6>(iv) = data.f[i].toVector();
        else if (t <= 3)
          h[iv] = data.f[i].angular()[t - 1];
        else
          h[iv] = data.f[i].linear()[t - 4];
        const pin::JointIndex p = model.parents[i];
        if (p > 0)
          data.f[p] += data.liMi[i].act(data.f[i]);
      }
    }

    // H = U D U^T on the kinematic tree (Pinocchio's cholesky::decompose, the same
    // recursion): U(i, j) is non-zero only where dof i is an ancestor of dof j, and the
    // descendants of j are the contiguous j+1 .. j+nvt. U is kept row-major so that those
    // row segments are contiguous. Reads the upper triangle of Hs. False if not PD.
    bool factorise(const Mat & Hs)
    {
      double * U = Ur.data();
      for (int j = nv - 1; j >= 0; --j)
      {
        const int nvt = data.nvSubtree_fromRow[(std::size_t)j] - 1;
        const double * uj = U + (std::size_t)j * nv + j + 1;
        double acc = 0.0;
        for (int c = 0; c < nvt; ++c)
        {
          DUt[c] = uj[c] * Dd[j + 1 + c];
          acc += uj[c] * DUt[c];
        }
        Dd[j] = Hs(j, j) - acc;
        if (!(Dd[j] > 0.0) || !std::isfinite(Dd[j]))
          return false;
        Dinv[j] = 1.0 / Dd[j];
        for (int i = data.parents_fromRow[(std::size_t)j]; i >= 0; i = data.parents_fromRow[(std::size_t)i])
        {
          const double * ui = U + (std::size_t)i * nv + j + 1;
          double a = 0.0;
          for (int c = 0; c < nvt; ++c)
            a += ui[c] * DUt[c];
          U[(std::size_t)i * nv + j] = (Hs(i, j) - a) * Dinv[j];
        }
      }
      return true;
    }

    // Y <- U^-1 Y (row-major Y, all columns at once: contiguous, vectorised rows).
    void Uiv(MatR & Y) const
    {
      const int C = (int)Y.cols();
      double * y = Y.data();
      const double * U = Ur.data();
      for (int r = nv - 2; r >= 0; --r)
      {
        const int nvt = data.nvSubtree_fromRow[(std::size_t)r] - 1; // descendants r+1..r+nvt
        double * yr = y + (std::size_t)r * C;
        for (int j = r + 1; j <= r + nvt; ++j)
        {
          const double u = U[(std::size_t)r * nv + j];
          const double * yj = y + (std::size_t)j * C;
          for (int c = 0; c < C; ++c)
            yr[c] -= u * yj[c];
        }
      }
    }

    // x <- U^-T x.
    void Utiv(Vec & x) const
    {
      const double * U = Ur.data();
      for (int r = 0; r < nv - 1; ++r)
      {
        const int nvt = data.nvSubtree_fromRow[(std::size_t)r] - 1;
        const double xr = x[r];
        for (int j = r + 1; j <= r + nvt; ++j)
          x[j] -= U[(std::size_t)r * nv + j] * xr;
      }
    }

    // stance.dynamics.solve(..., implicit_dt = dt_implicit): a, F (the wrenches (f, n) of
    // the floor on each foot at its contact point). Leaves data at (q, v).
    //
    // With H + dt D = U D U^T (Pinocchio's tree-sparse factorisation) and Z = U^-1 [b, Jc^T]:
    //   S = Jc H^-1 Jc^T = Z_J^T D^-1 Z_J,   Jc H^-1 b = Z_J^T D^-1 z_b,
    //   a = U^-T D^-1 (z_b + Z_J F):  the Schur-complement solve of stance.dynamics.solve_kkt.
    //
    // The Schur complement is singular when LAPACK's estimate of its reciprocal condition
    // is <= 1e-14 (stance.dynamics.SINGULAR_RCOND); without `estimate_rcond` a cheap bound
    // (rcond_of_S) settles it and the estimate runs only when the bound does not.
    //
    // `terms_ready`: terms(q, v) was just called (by the inverse-dynamics law at the same
    // state): the forward pass is shared.
    int solve(const Vec & q, const Vec & v, const Vec & tau, double dt_implicit,
              bool estimate_rcond = true, bool terms_ready = false)
    {
      if (!terms_ready)
        terms(q, v);
      uc = -(kd.cwiseProduct(vc) + kp.cwiseProduct(ec));
      b = tau - (h + damping.cwiseProduct(v));
      Hb.leftCols<6>() = data.M.topLeftCorner<6, 6>().selfadjointView<Eigen::Upper>();
      Hb.rightCols(nv - 6) = data.M.topRightCorner(6, nv - 6); // base rows of H, no dt D
      if (dt_implicit > 0.0)
        data.M.diagonal() += dt_implicit * damping;
      if (!factorise(data.M))
        return H_NOT_PD;
      for (;;) // stance.joint_limits.solve_held: release the most pulling limit, solve again
      {
        const int nh = (int)hidx.size();
        Y.col(0) = b;
        Y.middleCols(1, m) = Jc.transpose();
        held_columns();
        Uiv(Y);
        DiZ = Dinv.asDiagonal() * Y;
        S.noalias() = Y.rightCols(M).transpose() * DiZ.rightCols(M);
        r.head(m) = uc - drift;
        for (int i = 0; i < nh; ++i)
        {
          const int j = hidx[i];
          const double lim = held[j] > 0 ? upper[j] : lower[j];
          r[m + i] = -lkd * v[6 + j] - lkp * (q[7 + j] - lim);
        }
        r.noalias() -= Y.rightCols(M).transpose().lazyProduct(DiZ.col(0));
        llt_S.compute(S);
        rcond = llt_S.info() == Eigen::Success ? rcond_of_S(estimate_rcond) : 0.0;
        deficient = !(rcond > kSingularRcond);
        if (!deficient)
          F = llt_S.solve(r);
        else
        {
          rcond = 0.0; // lstsq, minimum-norm F (numpy's cut-off: eps max(m, n) s_max)
          F = S.jacobiSvd(Eigen::ComputeThinU | Eigen::ComputeThinV).solve(r);
        }
        a = DiZ.col(0);
        a.noalias() += DiZ.rightCols(M).lazyProduct(F);
        Utiv(a);
        int release = -1; // max over (pull, joint) as Python's max of tuples
        double most = 0.0;
        for (int i = 0; i < nh; ++i)
        {
          const double pull = held[hidx[i]] * F[m + i];
          if (pull > 0.0 && (release < 0 || pull >= most))
          {
            release = hidx[i];
            most = pull;
          }
        }
        if (release < 0)
          return OK;
        held[release] = 0;
        resize_rows();
      }
    }

    // The reciprocal 1-norm condition of S = L L^T: Eigen's estimate (the Hager-Higham
    // estimator of LAPACK's pocon), or, when `estimate` is false and it proves the same
    // decision, the lower bound 1 / (|S|_1 sqrt(m) |L^-1|_F^2) (|S^-1|_1 <= sqrt(m) |S^-1|_2
    // <= sqrt(m) |L^-1|_F^2; the estimators never return less than the true rcond).
    double rcond_of_S(bool estimate)
    {
      if (!estimate)
      {
        // |L^-1|_F^2 by forward substitution, column by column of the identity
        const int m = (int)S.rows();
        const Mat & L = llt_S.matrixLLT(); // lower triangle holds L
        double fro2 = 0.0;
        for (int c = 0; c < m; ++c)
        {
          for (int i = 0; i < c; ++i)
            w[i] = 0.0;
          for (int i = c; i < m; ++i)
          {
            double x = i == c ? 1.0 : 0.0;
            for (int j = c; j < i; ++j)
              x -= L(i, j) * w[j];
            w[i] = x / L(i, i);
            fro2 += w[i] * w[i];
          }
        }
        double norm1 = 0.0;
        for (int c = 0; c < m; ++c)
          norm1 = std::max(norm1, S.col(c).cwiseAbs().sum());
        const double bound = 1.0 / (norm1 * std::sqrt((double)m) * fro2);
        if (bound > kSingularRcond)
          return bound;
      }
      return llt_S.rcond();
    }

    // stance.integrator.step, "semi-implicit": v+ = v + dt a, q+ = q (+) dt v+; with
    // limits, a free joint that would pass one is set on it and marked `arriving` (stop()
    // then makes the stop inelastic, after the row of this step is logged).
    int step(const Vec & q, const Vec & v, const Vec & tau, double dt, Vec & q_next, Vec & v_next,
             bool estimate_rcond = true, bool terms_ready = false)
    {
      const int st = solve(q, v, tau, dt, estimate_rcond, terms_ready);
      if (st != OK)
        return st;
      v_next = v + dt * a;
      pin::integrate(model, q, dt * v_next, q_next);
      if (limits)
        for (int j = 0; j < nv - 6; ++j)
        {
          const double x = q_next[7 + j];
          if (held[j] != 0)
            continue;
          if (x > upper[j] + kHoldTol)
            arriving[j] = 1;
          else if (x < lower[j] - kHoldTol)
            arriving[j] = -1;
          else
            continue;
          q_next[7 + j] = arriving[j] > 0 ? upper[j] : lower[j];
        }
      return OK;
    }

    bool stopping() const
    {
      for (int x : arriving)
        if (x != 0)
          return true;
      return false;
    }

    // ContactSet.from_state(..., floor_z): where foot i is welded when it touches down at
    // q, its contact frame put on the floor plane, flat, with its x, y and yaw.
    pin::SE3 placed(int i, const Vec & q, double floor_z)
    {
      pin::forwardKinematics(model, data, q);
      pin::updateFramePlacements(model, data);
      const pin::SE3 & M = data.oMf[frame[i]];
      Vec3 p = M.translation();
      p[2] = floor_z;
      return pin::SE3(rot_z(matrix_to_rpy(M.rotation())[2]), p);
    }

    // The total floor wrench the motion implies, (f, n about the world origin), world
    // axes: the base rows of H a + h are the whole robot's (dh/dt - m g) in the root
    // frame (Newton-Euler; stance.zmp.centroidal_floor_wrench). After solve().
    Vec6 floor_wrench_from_motion() const
    {
      const Vec6 wb = Hb.lazyProduct(a) + h.head<6>();
      const pin::SE3 & B = data.oMi[1];
      Vec6 w;
      w.head<3>() = B.rotation() * wb.head<3>();
      w.tail<3>() = B.rotation() * wb.tail<3>() + B.translation().cross(w.head<3>());
      return w;
    }

    // Centre of mass [m], world, from data.oMi (after solve()).
    Vec3 com() const
    {
      Vec3 c = Vec3::Zero();
      double m = 0.0;
      for (int j = 1; j < model.njoints; ++j)
      {
        const pin::Inertia & I = model.inertias[j];
        c += I.mass() * data.oMi[j].act(I.lever());
        m += I.mass();
      }
      return c / m;
    }
  };
} // namespace sf
