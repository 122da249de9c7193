// Point and segment checks on an occupancy grid, in C++: the same answers as
// lwplan_ompl/segments.py's SegmentChecker (point_free, first_hit), step for step.
//
// The walk is the grid traversal of Amanatides and Woo (1987): every cell a straight segment
// crosses is visited in order, both side cells count where it passes exactly through a corner,
// and a precomputed lower bound on the distance to the nearest obstacle (in cells) lets a long
// walk through open space jump ahead. Every floating-point operation is the one the Python
// reference makes, in the same order (build with -ffp-contract=off), so that both paths give
// bit-identical answers and therefore identical planner runs for one seed.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

namespace lwplan {

constexpr double kTie = 1e-9;
constexpr double kSkipCells = 3.0;

struct GridWalk {
    std::vector<std::uint8_t> occ;  // row-major, 1 = occupied
    std::vector<float> bound;       // lower bound on obstacle distance, cells, per k x k block
    std::vector<float> clearance;   // metres, per cell (cell centre to nearest obstacle centre);
                                    // empty: asked of `clearance_fallback` (large maps)
    double (*clearance_fallback)(const void *ctx, double x, double y) = nullptr;
    const void *fallback_ctx = nullptr;
    long w = 0, h = 0;
    double ox = 0.0, oy = 0.0, res = 1.0, inv = 1.0;
    long k = 1, wk = 1;
    bool skips = false;

    // Continuous cell coordinates -> cell, false when outside (NaN included).
    bool cell(double fx, double fy, long &row, long &col) const {
        if (!(0.0 <= fx && fx <= (double)w && 0.0 <= fy && fy <= (double)h)) return false;
        col = std::min((long)fx, w - 1);
        row = std::min((long)fy, h - 1);
        return true;
    }

    bool point_free(double x, double y) const {
        long r, c;
        if (!cell((x - ox) * inv, (y - oy) * inv, r, c)) return false;
        return !occ[r * w + c];
    }

    // Clearance in metres of a free point (0 on an obstacle or outside), as the Python
    // checker's clearance(): the cell from floor((x - ox) / res).
    double clearance_at(double x, double y) const {
        if (!point_free(x, y)) return 0.0;
        if (clearance.empty()) return clearance_fallback ? clearance_fallback(fallback_ctx, x, y) : 0.0;
        long col = (long)std::floor((x - ox) / res);
        long row = (long)std::floor((y - oy) / res);
        col = std::min(std::max(col, 0L), w - 1);
        row = std::min(std::max(row, 0L), h - 1);
        return (double)clearance[row * w + col];
    }

    static double clamp01(double t) { return std::max(0.0, std::min(1.0, t)); }

    // Fraction t in [0, 1] where the segment enters its first occupied cell (or leaves the
    // map); -1 when the whole segment is free.
    double first_hit(double x0, double y0, double x1, double y1) const {
        const double fx0 = (x0 - ox) * inv, fy0 = (y0 - oy) * inv;
        const double fx1 = (x1 - ox) * inv, fy1 = (y1 - oy) * inv;
        long r, c;
        if (!cell(fx0, fy0, r, c)) return 0.0;
        if (!std::isfinite(fx1) || !std::isfinite(fy1)) return 0.0;
        if (occ[r * w + c]) return 0.0;
        long re, ce;
        bool outside = false;
        if (!cell(fx1, fy1, re, ce)) {
            // leaves the map: walk up to the border, then report the exit
            re = (long)std::min(std::max(fy1, 0.0), (double)(h - 1));
            ce = (long)std::min(std::max(fx1, 0.0), (double)(w - 1));
            outside = true;
        }
        if (r == re && c == ce) return outside ? 1.0 : -1.0;
        const double dx = fx1 - fx0, dy = fy1 - fy0;
        const double inf = std::numeric_limits<double>::infinity();
        const double length = std::sqrt(dx * dx + dy * dy);
        double d = (double)bound[(r / k) * wk + c / k];
        if (d > length && !outside) return -1.0;
        long step_c, step_r;
        double t_dx, t_mx, t_dy, t_my;
        if (dx > 0) {
            step_c = 1; t_dx = 1.0 / dx; t_mx = ((double)(c + 1) - fx0) / dx;
        } else if (dx < 0) {
            step_c = -1; t_dx = -1.0 / dx; t_mx = (fx0 - (double)c) / -dx;
        } else {
            step_c = 0; t_dx = inf; t_mx = inf;
        }
        if (dy > 0) {
            step_r = 1; t_dy = 1.0 / dy; t_my = ((double)(r + 1) - fy0) / dy;
        } else if (dy < 0) {
            step_r = -1; t_dy = -1.0 / dy; t_my = (fy0 - (double)r) / -dy;
        } else {
            step_r = 0; t_dy = inf; t_my = inf;
        }
        long remaining = std::labs(ce - c) + std::labs(re - r);
        double t = 0.0;
        long stop = 0;
        if (skips && length > 2.0 * kSkipCells && 0.0 < fx1 && fx1 < (double)w && 0.0 < fy1 &&
            fy1 < (double)h) {
            stop = d >= kSkipCells
                       ? remaining
                       : remaining - 1 - (long)((kSkipCells - d) / (1.5 * (double)k));
            if (stop < 0) stop = 0;
        }
        while (true) {
            while (remaining > stop) {
                if (t_mx < t_my - kTie) {
                    t = t_mx; c += step_c; t_mx += t_dx; remaining -= 1;
                } else if (t_my < t_mx - kTie) {
                    t = t_my; r += step_r; t_my += t_dy; remaining -= 1;
                } else {  // through a corner: both side cells count
                    t = t_mx;
                    if (0 <= c + step_c && c + step_c < w && occ[r * w + c + step_c])
                        return clamp01(t);
                    if (0 <= r + step_r && r + step_r < h && occ[(r + step_r) * w + c])
                        return clamp01(t);
                    c += step_c; r += step_r; t_mx += t_dx; t_my += t_dy; remaining -= 2;
                }
                if (!(0 <= c && c < w && 0 <= r && r < h)) return clamp01(t);
                if (occ[r * w + c]) return clamp01(t);
            }
            if (remaining <= 0) break;
            d = (double)bound[(r / k) * wk + c / k];
            if (d < kSkipCells) {
                stop = remaining - 1 - (long)((kSkipCells - d) / (1.5 * (double)k));
                if (stop < 0) stop = 0;
                continue;
            }
            // every point within d cells of the current cell is in a free cell: jump
            t += (d - kTie) / length;
            if (t >= 1.0) return -1.0;
            const double fx = fx0 + t * dx, fy = fy0 + t * dy;
            c = std::min((long)fx, w - 1);
            r = std::min((long)fy, h - 1);
            if (step_c > 0) t_mx = ((double)(c + 1) - fx0) / dx;
            else if (step_c < 0) t_mx = (fx0 - (double)c) / -dx;
            if (step_r > 0) t_my = ((double)(r + 1) - fy0) / dy;
            else if (step_r < 0) t_my = (fy0 - (double)r) / -dy;
            remaining = stop = std::labs(ce - c) + std::labs(re - r);
        }
        if (outside || occ[re * w + ce]) return 1.0;  // round-off can end the walk a cell early
        return -1.0;
    }
};

}  // namespace lwplan
