// The ZMP and the support polygon: stance.zmp (zmp_from_wrench, convex_hull, signed_margin)
// and stance.run.recorder.support_polygon_of, operation for operation.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "model.hpp"

namespace sf
{
  // stance.zmp.zmp_from_wrench: the ZMP of a total wrench (f, n about the origin).
  inline Vec2 zmp_from_wrench(const Vec6 & w, double floor_z)
  {
    if (w[2] <= kMinNormalForce)
      return Vec2(kNaN, kNaN);
    return Vec2((floor_z * w[0] - w[4]) / w[2], (floor_z * w[1] + w[3]) / w[2]);
  }

  // stance.zmp.convex_hull: monotone chain over the distinct points sorted (x, then y),
  // counter-clockwise, collinear points dropped. pts: x0, y0, x1, y1, ...
  inline std::vector<double> convex_hull(const std::vector<double> & pts)
  {
    typedef std::pair<double, double> P;
    std::vector<P> p;
    for (std::size_t i = 0; i + 1 < pts.size(); i += 2)
      p.emplace_back(pts[i], pts[i + 1]);
    std::sort(p.begin(), p.end());
    p.erase(std::unique(p.begin(), p.end()), p.end());
    std::vector<double> out;
    if (p.size() <= 2)
    {
      for (const P & x : p)
        out.insert(out.end(), {x.first, x.second});
      return out;
    }
    auto cross = [](const P & o, const P & a, const P & b) {
      return (a.first - o.first) * (b.second - o.second) - (a.second - o.second) * (b.first - o.first);
    };
    std::vector<P> lower, upper;
    for (const P & x : p)
    {
      while (lower.size() >= 2 && cross(lower[lower.size() - 2], lower.back(), x) <= 0)
        lower.pop_back();
      lower.push_back(x);
    }
    for (auto it = p.rbegin(); it != p.rend(); ++it)
    {
      while (upper.size() >= 2 && cross(upper[upper.size() - 2], upper.back(), *it) <= 0)
        upper.pop_back();
      upper.push_back(*it);
    }
    for (std::size_t i = 0; i + 1 < lower.size(); ++i)
      out.insert(out.end(), {lower[i].first, lower[i].second});
    for (std::size_t i = 0; i + 1 < upper.size(); ++i)
      out.insert(out.end(), {upper[i].first, upper[i].second});
    return out;
  }

  // stance.zmp.signed_margin: + inside the convex CCW polygon, - outside [m].
  inline double signed_margin(const Vec2 & p, const std::vector<double> & poly)
  {
    if (!p.allFinite())
      return kNaN;
    const int m = (int)poly.size() / 2;
    bool inside = true;
    double side_min = std::numeric_limits<double>::infinity();
    double out_min = std::numeric_limits<double>::infinity();
    for (int i = 0; i < m; ++i)
    {
      const int j = (i + 1) % m;
      const double ax = poly[2 * i], ay = poly[2 * i + 1];
      const double ex = poly[2 * j] - ax, ey = poly[2 * j + 1] - ay;
      const double len = std::sqrt(ex * ex + ey * ey);
      const double side = (ex * (p[1] - ay) - ey * (p[0] - ax)) / len;
      inside = inside && side >= 0;
      side_min = std::min(side_min, side);
      double s = ((p[0] - ax) * ex + (p[1] - ay) * ey) / (len * len);
      s = std::min(std::max(s, 0.0), 1.0);
      const double dx = ax + s * ex - p[0], dy = ay + s * ey - p[1];
      out_min = std::min(out_min, std::sqrt(dx * dx + dy * dy));
    }
    return inside ? side_min : -out_min;
  }

  // The soles: each foot's four corners in its joint's frame.
  struct Soles
  {
    std::vector<pin::JointIndex> joint;
    std::vector<Eigen::Matrix<double, 3, 4>> corners;

    // stance.zmp.sole_corners_world for foot i from placements oMi (after FK).
    Eigen::Matrix<double, 3, 4> world(int i, const Data & d) const
    {
      const pin::SE3 & M = d.oMi[joint[i]];
      Eigen::Matrix<double, 3, 4> w;
      for (int j = 0; j < 4; ++j)
        w.col(j) = M.rotation() * corners[i].col(j) + M.translation();
      return w;
    }

    // support_polygon_of: the hull of the soles of the active feet (flags, contact order).
    std::vector<double> polygon(const std::vector<int> & active, const Data & d) const
    {
      std::vector<double> pts;
      for (int i = 0; i < (int)joint.size(); ++i)
        if (active[i])
        {
          const Eigen::Matrix<double, 3, 4> w = world(i, d);
          for (int j = 0; j < 4; ++j)
            pts.insert(pts.end(), {w(0, j), w(1, j)});
        }
      return convex_hull(pts);
    }
  };
  // stance.zmp.signed_margin for any polygon: three or more vertices as above; two, the
  // segment (0 on it, - off it); one, the point; none: NaN.
  inline double signed_margin_any(const Vec2 & p, const std::vector<double> & poly)
  {
    const int m = (int)poly.size() / 2;
    if (!p.allFinite() || m == 0)
      return kNaN;
    if (m >= 3)
      return signed_margin(p, poly);
    const double ax = poly[0], ay = poly[1], bx = poly[2 * m - 2], by = poly[2 * m - 1];
    const double ex = bx - ax, ey = by - ay, ee = ex * ex + ey * ey;
    double s = 0.0;
    if (ee > 0)
      s = std::min(std::max(((p[0] - ax) * ex + (p[1] - ay) * ey) / ee, 0.0), 1.0);
    const double dx = ax + s * ex - p[0], dy = ay + s * ey - p[1];
    return -std::sqrt(dx * dx + dy * dy) + 0.0;
  }

  // stance.zmp.floor_support_margin, row by row: the ZMP's margin to the hull of the sole
  // corners on the floor of the feet pressed (a pressed foot with no corner on the floor:
  // its lowest corners). corners (n, k, 4, 3), on_floor (n, k, 4), loaded (n, k), zmp (n, 2);
  // out (n,): NaN where the ZMP is undefined or no foot is pressed.
  inline void floor_margins(int n, int k, const double * corners, const int * on_floor,
                            const int * loaded, const double * zmp, double * out)
  {
    std::vector<double> pts;
    for (int r = 0; r < n; ++r)
    {
      const Vec2 p(zmp[2 * r], zmp[2 * r + 1]);
      bool any = false;
      for (int f = 0; f < k; ++f)
        any = any || loaded[r * k + f];
      if (!p.allFinite() || !any)
      {
        out[r] = kNaN;
        continue;
      }
      pts.clear();
      for (int f = 0; f < k; ++f)
      {
        if (!loaded[r * k + f])
          continue;
        const double * c = corners + 12 * (r * k + f);
        const int * down = on_floor + 4 * (r * k + f);
        const bool some = down[0] || down[1] || down[2] || down[3];
        const double lowest = std::min(std::min(c[2], c[5]), std::min(c[8], c[11]));
        for (int j = 0; j < 4; ++j)
          if (some ? down[j] != 0 : c[3 * j + 2] <= lowest)
            pts.insert(pts.end(), {c[3 * j], c[3 * j + 1]});
      }
      out[r] = signed_margin_any(p, convex_hull(pts));
    }
  }
} // namespace sf
