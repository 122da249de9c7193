// Least-cost routes over a grid of cell costs, for the guidance repair and the route band
// (lwplan_ompl/repair.py), in C++.
//
// The cost of a route is the one scikit-image's MCP_Geometric gives (the Python fallback):
// each step from cell a to a neighbour b costs (cost[a] + cost[b]) / 2 times the step's length
// (1, or sqrt(2) for a diagonal step), and cells of infinite (or NaN) cost are impassable. The
// search is A* with the octile (4-connected: Manhattan) distance times the smallest finite cell
// cost as its heuristic, which never overestimates a route's remaining cost, so the route found
// is a least-cost one, as Dijkstra's search would find; it stops when the goal is settled, so on
// open ground it visits a narrow strip around the route instead of the whole map. Routes of
// equal cost may differ from the fallback's (ties are broken differently).
#pragma once

#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <queue>
#include <stdexcept>
#include <utility>
#include <vector>

namespace lwplan {

// Row-major cell indices of a least-cost route from cell s to cell g (both ends included), or
// an empty vector when no route exists. cost: h * w values, finite ones >= 0.
inline std::vector<std::int64_t> least_cost_route(const double *cost, long h, long w, long s,
                                                  long g, bool diagonal) {
    const long n = h * w;
    if (h < 1 || w < 1) throw std::invalid_argument("route grid must have at least 1 x 1 cells");
    if (n > (long)std::numeric_limits<std::int32_t>::max())
        throw std::invalid_argument("route grid has more cells than a search can index");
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
    const double diag = std::sqrt(2.0);
    const long gr = g / w, gc = g % w;
    auto heuristic = [&](long i) {
        const long dr = std::labs(i / w - gr), dc = std::labs(i % w - gc);
        if (!diagonal) return cmin * (double)(dr + dc);
        const long lo = dr < dc ? dr : dc, hi = dr < dc ? dc : dr;
        return cmin * ((double)(hi - lo) + diag * (double)lo);
    };

    std::vector<double> dist((std::size_t)n, inf);
    std::vector<std::int32_t> parent((std::size_t)n, -1);
    std::vector<std::uint8_t> settled((std::size_t)n, 0);
    using Entry = std::pair<double, std::int32_t>;  // (cost so far + heuristic, cell)
    std::priority_queue<Entry, std::vector<Entry>, std::greater<Entry>> open;
    dist[(std::size_t)s] = 0.0;
    open.emplace(heuristic(s), (std::int32_t)s);

    static const int kDr[8] = {-1, 1, 0, 0, -1, -1, 1, 1};
    static const int kDc[8] = {0, 0, -1, 1, -1, 1, -1, 1};
    const int moves = diagonal ? 8 : 4;
    while (!open.empty()) {
        const long u = open.top().second;
        open.pop();
        if (settled[(std::size_t)u]) continue;
        settled[(std::size_t)u] = 1;
        if (u == g) break;
        const long ur = u / w, uc = u % w;
        const double du = dist[(std::size_t)u], cu = cost[u];
        for (int m = 0; m < moves; ++m) {
            const long vr = ur + kDr[m], vc = uc + kDc[m];
            if (vr < 0 || vr >= h || vc < 0 || vc >= w) continue;
            const long v = vr * w + vc;
            const double cv = cost[v];
            if (settled[(std::size_t)v] || !std::isfinite(cv)) continue;
            const double d = du + 0.5 * (cu + cv) * (m < 4 ? 1.0 : diag);
            if (d < dist[(std::size_t)v]) {
                dist[(std::size_t)v] = d;
                parent[(std::size_t)v] = (std::int32_t)u;
                open.emplace(d + heuristic(v), (std::int32_t)v);
            }
        }
    }
    if (!settled[(std::size_t)g]) return {};
    std::vector<std::int64_t> route;
    for (long c = g; c != -1; c = parent[(std::size_t)c]) route.push_back(c);
    return std::vector<std::int64_t>(route.rbegin(), route.rend());
}

}  // namespace lwplan
