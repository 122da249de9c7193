// Nearest neighbours in the plane for OMPL's RRT, for the dataset generator.
//
// The generator runs OMPL's RRT fifty times per task on a 2-D map. With the compiled checks,
// most of each run is RRT's nearest-neighbour search: OMPL's default structure (GNAT, a metric
// tree that only knows distances) answers each query in about a microsecond through a
// std::function distance. PlaneNearest keeps the motions in a 2-d tree on their (x, y), split
// on x and y in turn and filled as the planner adds them, and answers a query with the exact
// nearest motion by the same Euclidean distance (squared: the same order). RRT takes it in
// place of its default: the planner's `nn_` member, which OMPL fills at setup only while it is
// empty (lwplan_ompl.native.plane_nearest finds and checks the member; see rrt_nearest_slot
// below).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <memory>
#include <stdexcept>
#include <utility>
#include <vector>

#include "ompl_layout.hpp"

namespace lwplan {

using RRTMotion = ompl::geometric::RRT::Motion;

class PlaneNearest : public ompl::NearestNeighbors<RRTMotion *> {
  public:
    // the (x, y) bounds of the space (motions outside them are kept in the border regions)
    PlaneNearest(double lox, double loy, double hix, double hiy)
        : box_{lox, loy, hix, hiy} {
        if (!(hix > lox) || !(hiy > loy) || !std::isfinite(hix - lox) || !std::isfinite(hiy - loy))
            throw std::invalid_argument("plane nearest: bounds must be finite with low < high");
        clear();
    }

    // RRT hands its distance (through the space) at setup; the plane's distance is the same
    // Euclidean distance on (x, y), so it is not needed.
    void setDistanceFunction(const DistanceFunction &) override {}
    bool reportsSortedResults() const override { return true; }

    void clear() override {
        nodes_.assign(1, Node{});
        all_.clear();
    }
    void add(RRTMotion *const &m) override {
        const double *p = xy(m);
        all_.push_back(m);
        Box box = box_;
        int at = 0, depth = 0;
        for (; nodes_[(std::size_t)at].left >= 0; ++depth) at = child(at, p[0], p[1], box);
        nodes_[(std::size_t)at].items.push_back(Entry{p[0], p[1], m});
        if (nodes_[(std::size_t)at].items.size() > kLeaf && depth + 2 < kMaxDepth) split(at, box);
    }
    bool remove(RRTMotion *const &m) override {  // RRT never removes: a plain search
        const auto it = std::find(all_.begin(), all_.end(), m);
        if (it == all_.end()) return false;
        all_.erase(it);
        for (Node &n : nodes_)
            for (auto e = n.items.begin(); e != n.items.end(); ++e)
                if (e->m == m) {
                    n.items.erase(e);
                    return true;
                }
        return true;
    }
    RRTMotion *nearest(RRTMotion *const &q) const override {
        if (all_.empty()) throw std::runtime_error("plane nearest: no elements");
        const double *p = xy(q);
        RRTMotion *best = nullptr;
        double best_d = std::numeric_limits<double>::infinity();
        // depth first, the query's side first; a region is skipped when the query's offsets
        // from it along x and y put it farther than the best motion so far
        Visit stack[kMaxDepth];
        int top = 0;
        stack[top++] = Visit{0, 0.0, 0.0};
        while (top > 0) {
            const Visit v = stack[--top];
            if (v.ox * v.ox + v.oy * v.oy > best_d) continue;
            const Node &n = nodes_[(std::size_t)v.node];
            if (n.left < 0) {
                for (const Entry &e : n.items) {
                    const double dx = e.x - p[0], dy = e.y - p[1], d = dx * dx + dy * dy;
                    if (d < best_d) {
                        best_d = d;
                        best = e.m;
                    }
                }
                continue;
            }
            const double diff = (n.axis == 0 ? p[0] : p[1]) - n.at;
            const int near = diff < 0.0 ? n.left : n.right, far = diff < 0.0 ? n.right : n.left;
            // the far side's offset along the split axis is the query's distance to the split
            // (or the region's own offset, when the query lies beyond the region already)
            const double gap = std::fabs(diff);
            stack[top++] = n.axis == 0 ? Visit{far, std::max(v.ox, gap), v.oy}
                                       : Visit{far, v.ox, std::max(v.oy, gap)};
            stack[top++] = Visit{near, v.ox, v.oy};
        }
        return best;
    }
    void nearestK(RRTMotion *const &q, std::size_t k, std::vector<RRTMotion *> &out) const override {
        std::vector<std::pair<double, RRTMotion *>> by = ranked(q);
        if (by.size() > k) by.resize(k);
        out.clear();
        for (auto &e : by) out.push_back(e.second);
    }
    void nearestR(RRTMotion *const &q, double radius,
                  std::vector<RRTMotion *> &out) const override {
        out.clear();
        for (auto &e : ranked(q))
            if (e.first <= radius * radius) out.push_back(e.second);
    }
    std::size_t size() const override { return all_.size(); }
    void list(std::vector<RRTMotion *> &out) const override { out = all_; }

  private:
    // a leaf splits beyond this many motions, at the middle of its longer side
    static constexpr std::size_t kLeaf = 32;
    // regions are halved at most this often (a leaf that deep stays one larger leaf), which
    // also bounds the query's stack: one pending region per level
    static constexpr int kMaxDepth = 128;
    struct Box {
        double lx, ly, hx, hy;
        // squared distance from (x, y) to the box (0 inside)
        double dist2(double x, double y) const {
            const double dx = x < lx ? lx - x : (x > hx ? x - hx : 0.0);
            const double dy = y < ly ? ly - y : (y > hy ? y - hy : 0.0);
            return dx * dx + dy * dy;
        }
    };
    struct Entry {
        double x, y;
        RRTMotion *m;
    };
    struct Visit {
        int node;
        double ox, oy;  // the query's distance from the node's region along x and y
    };
    struct Node {
        int left = -1, right = -1;  // children (a leaf: -1)
        int axis = 0;               // 0: split on x, 1: on y
        double at = 0.0;            // the split coordinate
        std::vector<Entry> items;   // a leaf's motions
    };

    // the child of inner node `at` that holds (x, y); `box` becomes its region
    int child(int at, double x, double y, Box &box) const {
        const Node &n = nodes_[(std::size_t)at];
        if ((n.axis == 0 ? x : y) < n.at) {
            (n.axis == 0 ? box.hx : box.hy) = n.at;
            return n.left;
        }
        (n.axis == 0 ? box.lx : box.ly) = n.at;
        return n.right;
    }
    void split(int at, const Box &box) {
        const bool on_x = box.hx - box.lx >= box.hy - box.ly;
        const double mid = on_x ? 0.5 * (box.lx + box.hx) : 0.5 * (box.ly + box.hy);
        // a region too small to halve (motions on one point) stays one larger leaf
        if (!(mid > (on_x ? box.lx : box.ly)) || !(mid < (on_x ? box.hx : box.hy))) return;
        std::vector<Entry> items = std::move(nodes_[(std::size_t)at].items);
        const int l = (int)nodes_.size();
        nodes_.resize(nodes_.size() + 2);
        Node &n = nodes_[(std::size_t)at];
        n.items.clear();
        n.axis = on_x ? 0 : 1;
        n.at = mid;
        n.left = l;
        n.right = l + 1;
        for (const Entry &e : items)
            nodes_[(std::size_t)((on_x ? e.x : e.y) < mid ? l : l + 1)].items.push_back(e);
    }
    static const double *xy(RRTMotion *m) {
        // RRT's Motion holds its state pointer first (RRT.h, 1.7.0), a RealVector state its
        // values array
        const ompl::base::State *s;
        std::memcpy(&s, static_cast<const void *>(m), sizeof s);
        return static_cast<const ompl::base::RealVectorStateView *>(s)->values;
    }
    // every element with its squared distance to q, nearest first (the rare k / r queries)
    std::vector<std::pair<double, RRTMotion *>> ranked(RRTMotion *q) const {
        const double *p = xy(q);
        std::vector<std::pair<double, RRTMotion *>> out;
        out.reserve(all_.size());
        for (const Node &n : nodes_)
            for (const Entry &e : n.items) {
                const double dx = e.x - p[0], dy = e.y - p[1];
                out.emplace_back(dx * dx + dy * dy, e.m);
            }
        std::stable_sort(out.begin(), out.end(),
                         [](const auto &a, const auto &b) { return a.first < b.first; });
        return out;
    }

    Box box_;
    std::vector<Node> nodes_;
    std::vector<RRTMotion *> all_;  // in the order they came (list())
};

// The byte offset of RRT's `nn_` member in a planner object, found from two values set through
// the wheel's own bindings just before (goal bias and range: `goalBias_` and `maxDistance_`,
// the two doubles that follow `sampler_` and `nn_`, 16 bytes each, in RRT.h 1.7.0), or -1
// when the pair is not found exactly once in the first `window` bytes or the two shared
// pointers before it are not empty (a planner set up already). The search reads only inside
// the planner object (RRT holds a random engine of several kilobytes after these members).
inline long rrt_nearest_slot(const void *planner, double bias, double range, long window) {
    const auto *base = static_cast<const unsigned char *>(planner);
    long found = -1;
    for (long off = 32; off + 16 <= window; off += 8) {
        double a, b;
        std::memcpy(&a, base + off, 8);
        std::memcpy(&b, base + off + 8, 8);
        if (a == bias && b == range) {
            if (found >= 0) return -1;
            found = off;
        }
    }
    if (found < 0) return -1;
    unsigned char zero[32] = {0};
    if (std::memcmp(base + found - 32, zero, 32) != 0) return -1;  // sampler_ and nn_ empty
    return found - 16;
}

}  // namespace lwplan
