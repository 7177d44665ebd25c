// The contact wrench cone of a rectangular sole as U w <= 0 (Caron, Pham, Nakamura, ICRA
// 2015, eq. 8; stance.contact_wrench.RectangularSole.face_matrix, row for row), and the map
// of a wrench at a contact point in world axes to the sole's centre in the sole's frame
// (stance.control.qp._to_sole).
#pragma once

#include "model.hpp"

namespace sf
{
  typedef Eigen::Matrix<double, 17, 6> Mat17x6;

  // U (17, 6) of a sole of half-lengths X, Y [m] on a floor of friction mu (the pyramid):
  // -f_z <= 0; |f_x|, |f_y| <= mu f_z; |n_x| <= Y f_z, |n_y| <= X f_z; the yaw moment
  // within n_min .. n_max, each absolute value opened both ways. w = (f, n).
  inline Mat17x6 face_matrix(double X, double Y, double mu)
  {
    Mat17x6 U = Mat17x6::Zero();
    U(0, 2) = -1.0;
    int r = 1;
    for (const double s : {1.0, -1.0})
    {
      U.row(r++) << s, 0, -mu, 0, 0, 0;
      U.row(r++) << 0, s, -mu, 0, 0, 0;
      U.row(r++) << 0, 0, -Y, s, 0, 0;
      U.row(r++) << 0, 0, -X, 0, s, 0;
    }
    for (const double a : {1.0, -1.0})
      for (const double b : {1.0, -1.0})
      {
        U.row(r++) << a * Y, b * X, -mu * (X + Y), a * mu, b * mu, 1.0;
        U.row(r++) << -a * Y, -b * X, -mu * (X + Y), a * mu, b * mu, -1.0;
      }
    return U;
  }

  // T (6, 6): a wrench (f, n) at a contact point, world axes, to the wrench about the sole's
  // centre in the sole's frame; r the contact point from the centre (world), R = R_world_sole.
  inline Mat6 to_sole(const Vec3 & r, const Mat3 & R)
  {
    Mat3 S;
    S << 0, -r[2], r[1], r[2], 0, -r[0], -r[1], r[0], 0;
    Mat6 T = Mat6::Zero();
    T.topLeftCorner<3, 3>() = R.transpose();
    T.bottomLeftCorner<3, 3>() = R.transpose() * S;
    T.bottomRightCorner<3, 3>() = R.transpose();
    return T;
  }
} // namespace sf
