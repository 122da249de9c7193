// Least-cost routes over a grid of cell costs, for the guidance repair and the route band
// (lwplan_ompl/repair.py), in C++.
//
// A step from cell a to cell b costs (cost[a] + cost[b]) / 2 times the length of the segment
// between their centres; cells of infinite (or NaN) cost are impassable. With `diagonal` the
// steps are those of a 16-neighbourhood: the 4 straight ones (length 1), the 4 diagonal ones
// (sqrt 2) except between two impassable cells that touch at the corner the step crosses (no
// straight motion passes there), and the 8 knight's moves (sqrt 5) whose segment crosses two
// passable cells. The 16 directions make a route's cost follow its Euclidean length closely
// (within 3 %, against 8 % for 8 directions), so that of the many routes an 8-neighbourhood
// finds equally short, the one kept goes the way round the obstacles the shortest path goes.
// Without `diagonal`, the 4 straight steps only. The route is returned 8-connected: a knight's
// move is written as its two steps through the first cell it crosses.
//
// The search is A* with the straight-line (4-connected: Manhattan) distance times the smallest
// finite cell cost as its heuristic, which never overestimates a route's remaining cost, so the
// route found is a least-cost one; it stops when the goal is settled, so on open ground it
// visits a strip around the route instead of the whole map. Among routes of equal cost, cells
// nearer the straight line from start to goal are settled first.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <functional>
#include <limits>
#include <queue>
#include <stdexcept>
#include <utility>
#include <vector>

namespace lwplan {

// Row-major cell indices of a least-cost route from cell s to cell g (both ends included), or
// an empty vector when no route exists; *total gets the route's cost. cost: h * w values, finite
// ones >= 0.
inline std::vector<std::int64_t> least_cost_route(const double *cost, long h, long w, long s,
                                                  long g, bool diagonal, double *total) {
    if (h < 1 || w < 1) throw std::invalid_argument("route grid must have at least 1 x 1 cells");
    const long kMaxCells = (long)std::numeric_limits<std::int32_t>::max();
    if (h > kMaxCells / w)
        throw std::invalid_argument("route grid has more cells than a search can index");
    const long n = h * w;
    if (s < 0 || s >= n || g < 0 || g >= n)
        throw std::invalid_argument("route start or goal lies outside the grid");
    double cmin = std::numeric_limits<double>::infinity();
    for (long i = 0; i < n; ++i) {
        const double c = cost[i];
        if (std::isfinite(c)) {
            if (c < 0.0) throw std::invalid_argument("route cell costs must be >= 0");
            if (c < cmin) cmin = c;
        }
    }
    if (!std::isfinite(cost[s]) || !std::isfinite(cost[g])) return {};

    const double inf = std::numeric_limits<double>::infinity();
    const long sr = s / w, sc = s % w, gr = g / w, gc = g % w;
    auto heuristic = [&](long r, long c) {
        const double dr = (double)(r - gr), dc = (double)(c - gc);
        return cmin * (diagonal ? std::sqrt(dr * dr + dc * dc) : std::fabs(dr) + std::fabs(dc));
    };
    // distance from the start-goal line, for settling the nearer of two equal cells first
    const double lr = (double)(gr - sr), lc = (double)(gc - sc);
    const double lnorm = std::max(1.0, std::sqrt(lr * lr + lc * lc));
    auto off_line = [&](long r, long c) {
        return std::fabs((double)(c - sc) * lr - (double)(r - sr) * lc) / lnorm;
    };
    auto passable = [&](long r, long c) {
        return r >= 0 && r < h && c >= 0 && c < w && std::isfinite(cost[r * w + c]);
    };

    // the moves: (row step, column step, length); knight's moves cross the cells (a) and (b)
    struct Move {
        int dr, dc;
        double len;
        int ar, ac, br, bc;
    };
    const double d2 = std::sqrt(2.0), d5 = std::sqrt(5.0);
    std::vector<Move> moves = {{-1, 0, 1.0, 0, 0, 0, 0}, {1, 0, 1.0, 0, 0, 0, 0},
                               {0, -1, 1.0, 0, 0, 0, 0}, {0, 1, 1.0, 0, 0, 0, 0}};
    if (diagonal) {
        for (int dr : {-1, 1})
            for (int dc : {-1, 1}) moves.push_back({dr, dc, d2, dr, 0, 0, dc});
        for (int dr : {-1, 1})
            for (int dc : {-2, 2}) moves.push_back({dr, dc, d5, 0, dc / 2, dr, dc / 2});
        for (int dr : {-2, 2})
            for (int dc : {-1, 1}) moves.push_back({dr, dc, d5, dr / 2, 0, dr / 2, dc});
    }

    std::vector<double> dist((std::size_t)n, inf);
    std::vector<std::int32_t> parent((std::size_t)n, -1);
    std::vector<std::uint8_t> settled((std::size_t)n, 0);
    struct Entry {
        double f, off;
        std::int32_t cell;
        bool operator>(const Entry &o) const {
            if (f != o.f) return f > o.f;
            if (off != o.off) return off > o.off;
            return cell > o.cell;
        }
    };
    std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> open;
    dist[(std::size_t)s] = 0.0;
    open.push({heuristic(sr, sc), 0.0, (std::int32_t)s});

    while (!open.empty()) {
        const long u = open.top().cell;
        open.pop();
        if (settled[(std::size_t)u]) continue;
        settled[(std::size_t)u] = 1;
        if (u == g) break;
        const long ur = u / w, uc = u % w;
        const double du = dist[(std::size_t)u], cu = cost[u];
        for (const Move &m : moves) {
            const long vr = ur + m.dr, vc = uc + m.dc;
            if (!passable(vr, vc)) continue;
            const long v = vr * w + vc;
            if (settled[(std::size_t)v]) continue;
            if (m.len == d2 && !passable(ur + m.ar, uc + m.ac) && !passable(ur + m.br, uc + m.bc))
                continue;  // a corner pinch
            if (m.len == d5 && !(passable(ur + m.ar, uc + m.ac) && passable(ur + m.br, uc + m.bc)))
                continue;  // a knight's move over an impassable cell
            const double d = du + 0.5 * (cu + cost[v]) * m.len;
            if (d < dist[(std::size_t)v]) {
                dist[(std::size_t)v] = d;
                parent[(std::size_t)v] = (std::int32_t)u;
                open.push({d + heuristic(vr, vc), off_line(vr, vc), (std::int32_t)v});
            }
        }
    }
    if (!settled[(std::size_t)g]) return {};
    *total = dist[(std::size_t)g];
    std::vector<std::int64_t> back;  // goal to start, knight's moves split in two
    for (long c = g; c != -1; c = parent[(std::size_t)c]) {
        back.push_back(c);
        const long p = parent[(std::size_t)c];
        if (p == -1) continue;
        const long dr = c / w - p / w, dc = c % w - p % w;
        if (std::labs(dr) + std::labs(dc) == 3)  // through the first cell the move crosses
            back.push_back(std::labs(dc) == 2 ? p + dc / 2 : p + (dr / 2) * w);
    }
    return std::vector<std::int64_t>(back.rbegin(), back.rend());
}

}  // namespace lwplan
