// stance.zmp.centroidal_momenta for every row of a log in one call: per state (q, v),
// Pinocchio's computeCentroidalMomentum (its forward kinematics with velocities, then the
// momentum about the CoM in world axes), the CoM, and the world placements of some joints
// from the same kinematics. The same algorithm as the Python's Pinocchio; the floats differ
// by rounding only (this build's vector code and fused multiply-adds, -O3 -march=native).
// The recorder's post-pass (stance.zmp.momenta) takes only the joints' placements from it
// (the sole corners and contact points, to 4.4e-16 m): the momenta stay Pinocchio's own,
// whose rates the centroidal ZMP differences (tests/test_fast_batch.py).
#pragma once

#include <pinocchio/algorithm/centroidal.hpp>

#include "model.hpp"

namespace sf
{
  // n states Q (n, nq), V (n, nv) of the model of `spec` (its frames unused): h (n, 6)
  // (linear, angular about the CoM), c (n, 3), and for the nj joints `joints` (Pinocchio
  // ids) R (n, nj, 3, 3) row-major and p (n, nj, 3). Returns -1 for a joint id out of range.
  inline int centroidal_momenta(const SfModelSpec & spec, int n, const double * Q,
                                const double * V, int nj, const int * joints, double * h,
                                double * c, double * R, double * p)
  {
    const Model model = build_model(spec);
    for (int j = 0; j < nj; ++j)
      if (joints[j] < 0 || joints[j] >= model.njoints)
        return -1;
    Data data(model);
    typedef Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Mat3R;
    for (int k = 0; k < n; ++k)
    {
      const Eigen::Map<const Vec> q(Q + (std::ptrdiff_t)k * model.nq, model.nq);
      const Eigen::Map<const Vec> v(V + (std::ptrdiff_t)k * model.nv, model.nv);
      const pin::Force & hg = pin::computeCentroidalMomentum(model, data, q, v);
      Eigen::Map<Vec3>(h + 6 * (std::ptrdiff_t)k) = hg.linear();
      Eigen::Map<Vec3>(h + 6 * (std::ptrdiff_t)k + 3) = hg.angular();
      Eigen::Map<Vec3>(c + 3 * (std::ptrdiff_t)k) = data.com[0];
      for (int j = 0; j < nj; ++j)
      {
        const pin::SE3 & M = data.oMi[(pin::JointIndex)joints[j]];
        const std::ptrdiff_t o = (std::ptrdiff_t)k * nj + j;
        Eigen::Map<Mat3R>(R + 9 * o) = M.rotation();
        Eigen::Map<Vec3>(p + 3 * o) = M.translation();
      }
    }
    return 0;
  }
} // namespace sf
