// The hybrid guided sampler (the paper's Algorithm 1) in C++: with probability `bias` a state
// drawn from the guidance map (a cell with probability proportional to its weight, then a
// uniform point inside it), otherwise a state drawn uniformly over the space's bounds; headings
// and further RealVector dimensions uniform. Written to be called by OMPL's planners with no
// Python in the loop: the Python sampler (lwplan_ompl/sampler.py) pays one Python call per
// sample, which is a large share of an iteration once the validity checks are compiled too.
//
// Informed planners: once the planner has a solution of length c, uniform draws come from the
// ellipse |x - start| + |x - goal| <= c (inside the bounds) and guided draws outside it are
// redrawn, as lwplan_ompl.informed.InformedSet does. The best length is read through a Python
// callable every `refresh` draws (under the interpreter lock), the only Python this sampler
// calls while planning.
#pragma once

#include <Python.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <random>
#include <stdexcept>
#include <vector>

#include "ompl_layout.hpp"

namespace lwplan {

// A guidance map as a table to draw cells from: the cells of non-zero weight (row-major index)
// and the running sum of their weights.
struct GuidanceTable {
    std::vector<std::int64_t> cells;
    std::vector<double> cum;
    long w = 0;
    double ox = 0.0, oy = 0.0, res = 1.0;
};

// Draw counters shared by every sampler of one use_guidance call (and read by its Python
// SamplerStats), so that the counts outlive the samplers OMPL frees.
struct SampleCounters {
    std::atomic<std::uint64_t> drawn{0}, guided{0}, near{0};
};

class GuidedSampler : public ompl::base::StateSampler {
  public:
    GuidedSampler(int kind, int dims, std::vector<double> low, std::vector<double> high,
                  double bias, std::uint64_t seed,
                  std::shared_ptr<ompl::base::StateSampler> fallback,
                  std::shared_ptr<SampleCounters> counters)
        : ompl::base::StateSampler(nullptr), kind_(kind), dims_(dims), low_(std::move(low)),
          high_(std::move(high)), bias_(bias), gen_(seed), fallback_(std::move(fallback)),
          counters_(std::move(counters)) {
        if (!counters_) throw std::invalid_argument("the sampler needs its counters");
        if (kind_ != 0 && kind_ != 1) throw std::invalid_argument("space kind must be 0 or 1");
        const std::size_t need = kind_ == 1 ? 2 : (std::size_t)dims_;
        if (dims_ < 2 || low_.size() != need || high_.size() != need)
            throw std::invalid_argument("bounds must give low and high of every dimension");
        if (!(bias_ >= 0.0 && bias_ <= 1.0)) throw std::invalid_argument("bias must be in [0, 1]");
        if (!fallback_) throw std::invalid_argument("a default sampler is needed for near draws");
    }
    ~GuidedSampler() override {
        if (cost_fn_ != nullptr && Py_IsInitialized()) {
            PyGILState_STATE st = PyGILState_Ensure();
            Py_DECREF(cost_fn_);
            PyGILState_Release(st);
        }
    }

    // The map to draw from from now on (any thread; the sampler stays uniform until then).
    // `final` false: an early map (the route band) that a later one replaces, so the refresh
    // keeps its pending interval until the final map comes.
    void set_guidance(std::shared_ptr<const GuidanceTable> table, bool final = true) {
        if (table && (table->cells.empty() || table->cells.size() != table->cum.size()))
            throw std::invalid_argument("guidance table is empty or inconsistent");
        std::lock_guard<std::mutex> lock(keep_mutex_);
        kept_.push_back(table);
        awaiting_.store(!final, std::memory_order_release);
        table_.store(table.get(), std::memory_order_release);
    }

    // Informed planners: the foci (world x, y) of the informed ellipse; its length comes from
    // the refresh callable.
    void set_informed(double sx, double sy, double gx, double gy) {
        sx_ = sx; sy_ = sy; gx_ = gx; gy_ = gy;
        informed_ = true;
    }

    // A Python callable returning the best length so far (inf before a solution), called every
    // `every_pending` draws while no map has arrived and every `every_ready` draws after (not
    // at all after, unless `after_map`); it may hand over a map with set_guidance.
    void set_refresh(PyObject *fn, long every_pending, long every_ready, bool after_map) {
        if (every_pending < 1 || every_ready < 1)
            throw std::invalid_argument("refresh intervals must be >= 1 draw");
        Py_XINCREF(fn);
        if (cost_fn_ != nullptr) Py_DECREF(cost_fn_);
        cost_fn_ = fn;
        every_pending_ = every_pending;
        every_ready_ = every_ready;
        after_map_ = after_map;
        refreshing_ = fn != nullptr;
        until_refresh_ = 0;
    }

    void sampleUniform(ompl::base::State *state) override {
        if (refreshing_ && until_refresh_-- <= 0) refresh_cost();
        const GuidanceTable *table = table_.load(std::memory_order_acquire);
        const bool informed = informed_ && std::isfinite(cost_);
        double x = 0.0, y = 0.0;
        bool guided = false;
        for (int tries = 0;; ++tries) {
            guided = table != nullptr && bias_ > 0.0 && unit() < bias_;
            if (!guided || tries >= 64) {
                guided = false;
                if (informed) ellipse_point(x, y);
                else {
                    x = uniform(low_[0], high_[0]);
                    y = uniform(low_[1], high_[1]);
                }
                break;
            }
            guided_point(*table, x, y);
            if (!informed || std::hypot(x - sx_, y - sy_) + std::hypot(x - gx_, y - gy_) <= cost_)
                break;  // outside the informed set: a fresh draw, as the Python sampler does
        }
        write(state, x, y);
        counters_->drawn.fetch_add(1, std::memory_order_relaxed);
        if (guided) counters_->guided.fetch_add(1, std::memory_order_relaxed);
    }
    void sampleUniformNear(ompl::base::State *state, const ompl::base::State *near,
                           double distance) override {
        counters_->near.fetch_add(1, std::memory_order_relaxed);
        fallback_->sampleUniformNear(state, near, distance);
    }
    void sampleGaussian(ompl::base::State *state, const ompl::base::State *mean,
                        double stdDev) override {
        counters_->near.fetch_add(1, std::memory_order_relaxed);
        fallback_->sampleGaussian(state, mean, stdDev);
    }

    bool has_guidance() const { return table_.load(std::memory_order_acquire) != nullptr; }
    double cost() const { return cost_; }

  private:
    double unit() { return std::generate_canonical<double, 53>(gen_); }
    double uniform(double a, double b) { return a + (b - a) * unit(); }

    void guided_point(const GuidanceTable &t, double &x, double &y) {
        const double u = unit() * t.cum.back();
        std::size_t i = (std::size_t)(std::upper_bound(t.cum.begin(), t.cum.end(), u) -
                                      t.cum.begin());
        if (i >= t.cells.size()) i = t.cells.size() - 1;
        const std::int64_t cell = t.cells[i];
        const double row = (double)(cell / t.w), col = (double)(cell % t.w);
        x = t.ox + (col + unit()) * t.res;
        y = t.oy + (row + unit()) * t.res;
    }

    void ellipse_point(double &x, double &y) {
        const double d = std::hypot(gx_ - sx_, gy_ - sy_);
        const double c = std::max(cost_, d * (1.0 + 1e-9));
        const double a = c / 2.0, b = std::sqrt(std::max(c * c - d * d, 0.0)) / 2.0;
        const double th = std::atan2(gy_ - sy_, gx_ - sx_), ct = std::cos(th), st = std::sin(th);
        const double mx = (sx_ + gx_) / 2.0, my = (sy_ + gy_) / 2.0;
        for (int tries = 0; tries < 64; ++tries) {  // the ellipse may stick out of the map
            const double r = std::sqrt(unit()), phi = unit() * 2.0 * M_PI;
            const double u = a * r * std::cos(phi), v = b * r * std::sin(phi);
            x = mx + u * ct - v * st;
            y = my + u * st + v * ct;
            if (x >= low_[0] && x < high_[0] && y >= low_[1] && y < high_[1]) return;
        }
        x = uniform(low_[0], high_[0]);  // an ellipse mostly off the map: from the bounds
        y = uniform(low_[1], high_[1]);
    }

    void write(ompl::base::State *state, double x, double y) {
        if (kind_ == 1) {
            auto *cs = static_cast<ompl::base::CompoundState *>(state);
            double *xy = static_cast<ompl::base::RealVectorStateView *>(cs->components[0])->values;
            xy[0] = x;
            xy[1] = y;
            static_cast<ompl::base::SO2StateView *>(cs->components[1])->value =
                uniform(-M_PI, M_PI);
            return;
        }
        double *v = static_cast<ompl::base::RealVectorStateView *>(state)->values;
        v[0] = x;
        v[1] = y;
        for (int i = 2; i < dims_; ++i) v[i] = uniform(low_[i], high_[i]);
    }

    void refresh_cost() {
        PyGILState_STATE st = PyGILState_Ensure();
        PyObject *r = PyObject_CallNoArgs(cost_fn_);
        double c = cost_;
        if (r != nullptr) {
            c = PyFloat_AsDouble(r);
            Py_DECREF(r);
        }
        if (PyErr_Occurred()) {  // a failing callable leaves the informed set as it was
            PyErr_Clear();
            c = cost_;
        }
        PyGILState_Release(st);
        if (!std::isnan(c)) cost_ = c;
        const bool ready = table_.load(std::memory_order_acquire) != nullptr &&
                           !awaiting_.load(std::memory_order_acquire);
        if (ready && !after_map_) refreshing_ = false;  // nothing more to ask Python
        until_refresh_ = (ready ? every_ready_ : every_pending_) - 1;
    }

    int kind_, dims_;
    std::vector<double> low_, high_;
    double bias_;
    std::mt19937_64 gen_;
    std::shared_ptr<ompl::base::StateSampler> fallback_;
    std::atomic<const GuidanceTable *> table_{nullptr};
    std::atomic<bool> awaiting_{false};
    std::mutex keep_mutex_;
    std::vector<std::shared_ptr<const GuidanceTable>> kept_;
    PyObject *cost_fn_ = nullptr;
    long every_pending_ = 8, every_ready_ = 1024, until_refresh_ = 0;
    bool after_map_ = false, refreshing_ = false, informed_ = false;
    double cost_ = std::numeric_limits<double>::infinity();
    double sx_ = 0.0, sy_ = 0.0, gx_ = 0.0, gy_ = 0.0;
    std::shared_ptr<SampleCounters> counters_;
};

}  // namespace lwplan
