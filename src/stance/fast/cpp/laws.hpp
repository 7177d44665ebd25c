// The torque laws on the controller's command: the paper's eq. (12)
// (stance.control.paper.PaperLaw) and constrained inverse dynamics
// (stance.control.inverse_dynamics.InverseDynamicsLaw), on the active feet.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/QR>

#include "controller.hpp"
#include "dynamics.hpp"
#include "trajectory.hpp"

namespace sf
{
  enum LawKind
  {
    PAPER = 0,
    INVERSE_DYNAMICS = 1,
    QP = 2, // cpp/qp.hpp (configured by sf_qp_configure), run by Sim::control
  };

  struct Law
  {
    int kind;
    Vec hhat;                      // (n,) eq. (12)
    double base_weight, damping_step;
    bool use_load;
    std::vector<LoadShare> load;   // per foot
    // inverse dynamics, the last evaluation
    Vec a, rhs, F, sc, zr, uc, z, alpha;
    Mat Jt, AJ;
    Eigen::HouseholderQR<Mat> qr;

    Law(const SfConfig & c, int nv)
    : kind(c.law)
    , hhat(Eigen::Map<const Vec>(c.hhat, nv - 6))
    , base_weight(c.base_weight)
    , damping_step(c.damping_step)
    , use_load(c.use_load != 0)
    , load(c.nfeet)
    {
      if (kind != PAPER && kind != INVERSE_DYNAMICS && kind != QP)
        throw std::invalid_argument("law");
      for (int i = 0; i < c.nfeet && use_load; ++i)
        for (int b = c.load_start[i]; b < c.load_start[i + 1]; ++b)
        {
          load[i].t.push_back(c.load_t[b]);
          load[i].a.push_back(c.load_share[b]);
        }
      sc = Vec::Ones(nv);
      sc.head<6>().setConstant(1.0 / std::sqrt(base_weight));
    }

    // The torques of the law at (q, v) for the controller's command (contact order). The
    // inverse-dynamics law leaves `dyn` with its terms at (q, v) (the step may share them).
    void torques(double t, const Vec & q, const Vec & v, const Command & cmd, Dynamics & dyn,
                 Vec & tau)
    {
      const int nv = dyn.nv;
      tau.setZero(nv);
      if (kind == PAPER) // eq. (12): tau = Hhat (0, u_q)
      {
        tau.tail(nv - 6) = hhat.cwiseProduct(cmd.u);
        return;
      }
      dyn.terms(q, v);
      const int m = dyn.m;
      // desired_acceleration: argmin |a_j - u_q|^2 + w |a_b|^2 subject to Jc a = u_c - drift.
      // With a_b = z_b / sqrt(w), a_j = u_q + z_j it is the minimum-norm z of
      // [Jb / sqrt(w), Jj] z = u_c - drift - Jj u_q: z = Q R^-T r from the QR of that
      // matrix's transpose (the same solution as the KKT solve, backward stable: the Schur
      // complement Jc W^-1 Jc^T would square a condition of 3e4).
      uc = -(dyn.kd.cwiseProduct(dyn.vc) + dyn.kp.cwiseProduct(dyn.ec));
      zr = uc - dyn.drift;
      zr.noalias() -= dyn.Jc.rightCols(nv - 6) * cmd.u;
      Jt = (dyn.Jc * sc.asDiagonal()).transpose(); // (nv, m)
      qr.compute(Jt);
      const auto R = qr.matrixQR().topRows(m).template triangularView<Eigen::Upper>();
      R.transpose().solveInPlace(zr);
      z.setZero(nv);
      z.head(m) = zr;
      z.applyOnTheLeft(qr.householderQ());
      a = sc.cwiseProduct(z);
      a.tail(nv - 6) += cmd.u;
      // eq. (1): H a + h (+ the implicit friction dt D a the engine will apply)
      rhs.noalias() = dyn.data.M.selfadjointView<Eigen::Upper>() * a;
      rhs += dyn.h + dyn.damping.cwiseProduct(v);
      rhs += (damping_step * dyn.damping).cwiseProduct(a);
      distribute(t, dyn);
      tau.tail(nv - 6) = rhs.tail(nv - 6);
      tau.tail(nv - 6).noalias() -= dyn.Jc.rightCols(nv - 6).transpose() * F;
    }

    // InverseDynamicsLaw.distribute: Jb^T F = (H a + h)_base, F = A Jb (Jb^T A Jb)^-1 w with
    // A = diag(alpha_i I_6) the load shares (A = I, equal shares: the minimum-norm wrenches).
    void distribute(double t, const Dynamics & dyn)
    {
      const int m = dyn.m, na = (int)dyn.act.size();
      alpha.setOnes(na);
      if (use_load)
      {
        for (int j = 0; j < na; ++j)
          alpha[j] = load[dyn.act[j]].at(t);
        bool equal = alpha[0] > 0;
        for (int j = 1; j < na; ++j)
          equal = equal && alpha[j] == alpha[0];
        if (equal)
          alpha.setOnes();
      }
      AJ = dyn.Jc.leftCols<6>();
      for (int r = 0; r < m; ++r)
        AJ.row(r) *= alpha[r / 6];
      const Mat6 G = dyn.Jc.leftCols<6>().transpose() * AJ;
      F = AJ * G.partialPivLu().solve(Vec6(rhs.head<6>()));
    }
  };
} // namespace sf
