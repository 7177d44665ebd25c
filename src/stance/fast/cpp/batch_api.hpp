// The C functions of a run's setup and post-pass on whole arrays (issue 26:
// stance.fast.batch): the recorder's joint placements and momenta (centroidal.hpp), the
// servo goals' rate limit and the LIPM preview servo (sequences.hpp). Included once, by
// stance_fast.cpp (one translation unit), at its end.
#pragma once

#include "centroidal.hpp"
#include "sequences.hpp"

extern "C" {
// stance.zmp.centroidal_momenta of n states: 0, -1 a joint out of range, -2 the model failed.
int sf_centroidal_momenta(const SfModelSpec * spec, int n, const double * Q, const double * V,
                          int nj, const int * joints, double * h, double * c, double * R,
                          double * p)
{
  try { return sf::centroidal_momenta(*spec, n, Q, V, nj, joints, h, c, R, p); }
  catch (const std::exception &) { return -2; }
}
// stance.run.reference.rate_limited of K rows of n goals, in place.
void sf_rate_limited(int K, int n, const double * step, double * goals)
{ sf::rate_limited(K, n, step, goals); }
// stance.walk.lipm.com_from_zmp: the preview sums of ref (K + N,) and gp (N,), the recursion.
void sf_preview_servo(int K, int N, const double * coef, const double * x, const double * ref,
                      const double * gp, double * preview, double * rows, double * zmp)
{
  sf::preview_sums(K, N, ref, gp, preview);
  sf::preview_servo(K, coef, x, ref, preview, rows, zmp);
}
} // extern "C"
