// Sequential recursions of a run's setup and post-pass on plain doubles, in the Python's
// order of operations and without fused multiply-adds (fp-contract off on these functions
// alone): the same floats as the Python loops they replace, which stay the references
// (tests/test_fast_sequences.py holds them equal, bit for bit).
//  * rate_limited: stance.run.reference.rate_limited, the servo goals held to a speed (a
//    per-row numpy loop over 14 000 rows: 0.06 s of the 20-step walk).
//  * preview_sums and preview_servo: stance.walk.lipm.com_from_zmp, its preview sums (numpy's
//    matmul on a strided view, 14 000 x 1600 terms: 0.08 s for the walk's two axes) and its
//    3-state recursion (Python floats: 0.02 s).
#pragma once

#include <cmath>

namespace sf
{
  // numpy's maximum and minimum: NaN when either is NaN.
  inline double np_maximum(double a, double b)
  {
    return (std::isnan(a) || a >= b) ? a : b;
  }
  inline double np_minimum(double a, double b)
  {
    return (std::isnan(a) || a <= b) ? a : b;
  }

  // out (K, n) row-major, in place: out[k] = out[k-1] + clip(out[k] - out[k-1], -step, step)
  // (np.clip: minimum(maximum(x, lo), hi)), rows in order.
  __attribute__((optimize("fp-contract=off"))) inline void
  rate_limited(int K, int n, const double * step, double * out)
  {
    for (int k = 1; k < K; ++k)
    {
      const double * prev = out + (std::ptrdiff_t)(k - 1) * n;
      double * row = out + (std::ptrdiff_t)k * n;
      for (int j = 0; j < n; ++j)
        row[j] = prev[j] + np_minimum(np_maximum(row[j] - prev[j], -step[j]), step[j]);
    }
  }

  // com_from_zmp's preview sums: out[k] = sum_j ref[1 + k + j] gp[j], j = 0..N-1 in order
  // from 0 (numpy's matmul of the reference's sliding windows, a strided view it sums
  // without BLAS, term after term), k = 0..K-1. Eight k at a time: each sum keeps its
  // order, the eight are independent (vector code across k, not within a sum).
  __attribute__((optimize("fp-contract=off"))) inline void
  preview_sums(int K, int N, const double * ref, const double * gp, double * out)
  {
    const double * r = ref + 1;
    int k = 0;
    for (; k + 8 <= K; k += 8)
    {
      double acc[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
      for (int j = 0; j < N; ++j)
      {
        const double g = gp[j];
        const double * rk = r + k + j;
        for (int i = 0; i < 8; ++i)
          acc[i] += rk[i] * g;
      }
      for (int i = 0; i < 8; ++i)
        out[k + i] = acc[i];
    }
    for (; k < K; ++k)
    {
      double acc = 0.0;
      for (int j = 0; j < N; ++j)
        acc += r[k + j] * gp[j];
      out[k] = acc;
    }
  }

  // com_from_zmp's loop over K samples: coef (19,) = A (3, 3) row-major, B (3,), C (3,),
  // Gx (3,), Gi; x (3,) the initial state; refs (K,) the ZMP reference, preview (K,) its
  // preview sums. Writes the states rows (K, 3) and their ZMP zmp (K,).
  __attribute__((optimize("fp-contract=off"))) inline void
  preview_servo(int K, const double * coef, const double * x, const double * refs,
                const double * preview, double * rows, double * zmp)
  {
    const double a00 = coef[0], a01 = coef[1], a02 = coef[2], a10 = coef[3], a11 = coef[4],
                 a12 = coef[5], a20 = coef[6], a21 = coef[7], a22 = coef[8];
    const double b0 = coef[9], b1 = coef[10], b2 = coef[11];
    const double c0 = coef[12], c1 = coef[13], c2 = coef[14];
    const double g0 = coef[15], g1 = coef[16], g2 = coef[17], gi = coef[18];
    double x0 = x[0], x1 = x[1], x2 = x[2], e_sum = 0.0;
    for (int k = 0; k < K; ++k)
    {
      rows[3 * (std::ptrdiff_t)k] = x0;
      rows[3 * (std::ptrdiff_t)k + 1] = x1;
      rows[3 * (std::ptrdiff_t)k + 2] = x2;
      const double p = c0 * x0 + c1 * x1 + c2 * x2;
      zmp[k] = p;
      e_sum += p - refs[k];
      const double u = -gi * e_sum - (g0 * x0 + g1 * x1 + g2 * x2) - preview[k];
      const double n0 = a00 * x0 + a01 * x1 + a02 * x2 + b0 * u;
      const double n1 = a10 * x0 + a11 * x1 + a12 * x2 + b1 * u;
      const double n2 = a20 * x0 + a21 * x1 + a22 * x2 + b2 * u;
      x0 = n0;
      x1 = n1;
      x2 = n2;
    }
  }
} // namespace sf
