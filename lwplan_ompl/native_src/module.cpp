// lwplan_ompl._native: compiled grid validity checks for the ompl 1.7.0 wheel.
//
// GridChecker derives from ompl::base::StateValidityChecker and SegmentValidator from
// ompl::base::MotionValidator (declared in ompl_layout.hpp). Both are exposed through
// boost.python as subclasses of the wheel's own ob.StateValidityChecker / ob.MotionValidator
// (boost.python keeps one class registry per process, shared with the wheel's bindings), so
// si.setStateValidityChecker / si.setMotionValidator accept them and OMPL's planners call them
// with no Python in the loop. Neither holds the interpreter lock nor touches Python objects
// once built, and they only read their grid: safe for PRM's threads.
#include <boost/python.hpp>
#include <boost/python/stl_iterator.hpp>

#include <cstring>
#include <limits>
#include <new>
#include <memory>
#include <stdexcept>
#include <string>

#include "grid_walk.hpp"
#include "guided_objective.hpp"
#include "guided_sampler.hpp"
#include "ompl_layout.hpp"
#include "plane_nearest.hpp"
#include "route_search.hpp"

namespace bp = boost::python;
namespace ob = ompl::base;

namespace lwplan {

// How (x, y) is read from a state: kind 0 = RealVectorStateSpace (values[0], values[1]),
// kind 1 = SE2 and its Dubins / Reeds-Shepp subclasses (component 0 is RealVector(2)).
enum SpaceKind { kRealVector = 0, kSE2 = 1 };

inline const double *xy_of(const ob::State *s, int kind) {
    if (kind == kSE2) {
        const auto *cs = static_cast<const ob::CompoundState *>(s);
        return static_cast<const ob::RealVectorStateView *>(cs->components[0])->values;
    }
    return static_cast<const ob::RealVectorStateView *>(s)->values;
}

template <class T>
std::vector<T> copy_buffer(const bp::object &obj, std::size_t count, const char *what) {
    Py_buffer view;
    if (PyObject_GetBuffer(obj.ptr(), &view, PyBUF_C_CONTIGUOUS) != 0) bp::throw_error_already_set();
    std::vector<T> out;
    const bool ok = view.len == (Py_ssize_t)(count * sizeof(T));
    if (ok) {
        out.resize(count);
        if (count) std::memcpy(out.data(), view.buf, count * sizeof(T));
    }
    PyBuffer_Release(&view);
    if (!ok)
        throw std::invalid_argument(std::string(what) + ": buffer has " +
                                    std::to_string(view.len) + " bytes, expected " +
                                    std::to_string(count * sizeof(T)));
    return out;
}

// A grid whose clearance map is not copied (large maps, where the distance transform of the
// whole map is left until someone asks): clearance() calls the Python reference, under the
// interpreter lock. Planners that never ask for clearance never pay for it.
struct PythonClearance {
    PyObject *fn;
    explicit PythonClearance(PyObject *f) : fn(f) { Py_XINCREF(fn); }
    ~PythonClearance() {
        if (fn == nullptr || !Py_IsInitialized()) return;
        PyGILState_STATE st = PyGILState_Ensure();
        Py_DECREF(fn);
        PyGILState_Release(st);
    }
    static double call(const void *ctx, double x, double y) {
        const auto *self = static_cast<const PythonClearance *>(ctx);
        PyGILState_STATE st = PyGILState_Ensure();
        double out = 0.0;
        PyObject *r = PyObject_CallFunction(self->fn, "dd", x, y);
        if (r != nullptr) {
            out = PyFloat_AsDouble(r);
            Py_DECREF(r);
        }
        if (PyErr_Occurred()) {
            PyErr_Clear();
            out = 0.0;
        }
        PyGILState_Release(st);
        return out;
    }
};

struct GridWithFallback : GridWalk {
    std::unique_ptr<PythonClearance> fallback;
};

std::shared_ptr<GridWalk> make_grid(const bp::object &occ, const bp::object &bound,
                                    const bp::object &clearance, long w, long h, double ox,
                                    double oy, double res, long k, long wk, bool skips) {
    if (w < 1 || h < 1) throw std::invalid_argument("grid must have at least 1 x 1 cells");
    if (!(res > 0.0) || !std::isfinite(res))
        throw std::invalid_argument("grid resolution must be a positive number");
    if (k < 1 || wk < 1 || wk * k < w)
        throw std::invalid_argument("bound blocks do not cover the grid");
    const long hk = (h + k - 1) / k;
    auto g = std::make_shared<GridWithFallback>();
    g->occ = copy_buffer<std::uint8_t>(occ, (std::size_t)(w * h), "occupancy");
    g->bound = copy_buffer<float>(bound, (std::size_t)(hk * wk), "bound");
    if (PyCallable_Check(clearance.ptr())) {
        g->fallback = std::make_unique<PythonClearance>(clearance.ptr());
        g->clearance_fallback = &PythonClearance::call;
        g->fallback_ctx = g->fallback.get();
    } else {
        g->clearance = copy_buffer<float>(clearance, (std::size_t)(w * h), "clearance");
    }
    g->w = w; g->h = h; g->ox = ox; g->oy = oy; g->res = res; g->inv = 1.0 / res;
    g->k = k; g->wk = wk; g->skips = skips;
    return g;
}

bp::object py_first_hit(const GridWalk &g, double x0, double y0, double x1, double y1) {
    const double t = g.first_hit(x0, y0, x1, y1);
    return t < 0.0 ? bp::object() : bp::object(t);
}

int check_kind(int kind) {
    if (kind != kRealVector && kind != kSE2)
        throw std::invalid_argument("space kind must be 0 (RealVector) or 1 (SE2)");
    return kind;
}

// The state check of lwplan_ompl.validity.GridValidityChecker: with margin 0, (x, y) in a free
// cell; with a margin m in (0, half a cell), the cells of the four corners (x +- m, y +- m) of
// the square around it free (all the cells the square overlaps). The corners are computed as
// the Python checker computes them (x - m, x + m in metres, then point_free), so both give the
// same answers bit for bit.
class GridChecker : public ob::StateValidityChecker {
  public:
    GridChecker(std::shared_ptr<GridWalk> grid, int kind, double margin = 0.0)
        : ob::StateValidityChecker(nullptr), grid_(std::move(grid)), kind_(check_kind(kind)),
          margin_(margin) {
        if (!grid_) throw std::invalid_argument("GridChecker needs a grid");
        if (!(margin_ >= 0.0 && margin_ < 0.5 * grid_->res))
            throw std::invalid_argument("margin must be >= 0 and under half a cell");
        specs_.clearanceComputationType = ob::StateValidityCheckerSpecs::EXACT;
    }
    bool isValid(const ob::State *s) const override {
        const double *p = xy_of(s, kind_);
        return free_at(p[0], p[1]);
    }
    bool isValid(const ob::State *s, double &dist) const override {
        const double *p = xy_of(s, kind_);
        dist = grid_->clearance_at(p[0], p[1]);
        return free_at(p[0], p[1]);
    }
    double clearance(const ob::State *s) const override {
        const double *p = xy_of(s, kind_);
        return grid_->clearance_at(p[0], p[1]);
    }
    std::shared_ptr<GridWalk> grid() const { return grid_; }
    int kind() const { return kind_; }
    double margin() const { return margin_; }

  private:
    bool free_at(double x, double y) const {
        const double m = margin_;
        if (m == 0.0) return grid_->point_free(x, y);
        return grid_->point_free(x - m, y - m) && grid_->point_free(x + m, y - m) &&
               grid_->point_free(x - m, y + m) && grid_->point_free(x + m, y + m);
    }

    std::shared_ptr<GridWalk> grid_;
    int kind_;
    double margin_;
};

// Straight motions (RealVector, SE2): exact grid walk of (x, y); OMPL's valid / invalid motion
// counters are kept. On a hit the last valid state is interpolated as OMPL's RealVector and SE2
// spaces do (linear in every coordinate; the shorter way round for the heading).
class SegmentValidator : public ob::MotionValidator {
  public:
    SegmentValidator(std::shared_ptr<GridWalk> grid, int kind, int dims)
        : ob::MotionValidator(nullptr), grid_(std::move(grid)), kind_(check_kind(kind)),
          dims_(dims) {
        if (!grid_) throw std::invalid_argument("SegmentValidator needs a grid");
        if (kind_ == kRealVector && dims_ < 2)
            throw std::invalid_argument("a RealVector space needs at least 2 dimensions");
    }
    bool checkMotion(const ob::State *s1, const ob::State *s2) const override {
        return count(hit(s1, s2) < 0.0);
    }
    bool checkMotion(const ob::State *s1, const ob::State *s2,
                     std::pair<ob::State *, double> &lastValid) const override {
        const double t_hit = hit(s1, s2);
        if (t_hit < 0.0) return count(true);
        const double t = std::max(0.0, t_hit - 1e-6);
        if (lastValid.first != nullptr) interpolate(s1, s2, t, lastValid.first);
        lastValid.second = t;
        return count(false);
    }
    unsigned int valid_count() const { return __atomic_load_n(&valid_, __ATOMIC_RELAXED); }
    unsigned int invalid_count() const { return __atomic_load_n(&invalid_, __ATOMIC_RELAXED); }
    unsigned int checked_count() const { return valid_count() + invalid_count(); }
    // valid / checked motions (NaN before any), as the Python validator's valid_fraction()
    double valid_fraction() const {
        const unsigned int n = checked_count();
        return n ? (double)valid_count() / (double)n : std::nan("");
    }
    void reset_counts() {
        __atomic_store_n(&valid_, 0u, __ATOMIC_RELAXED);
        __atomic_store_n(&invalid_, 0u, __ATOMIC_RELAXED);
    }

  private:
    double hit(const ob::State *s1, const ob::State *s2) const {
        const double *a = xy_of(s1, kind_), *b = xy_of(s2, kind_);
        return grid_->first_hit(a[0], a[1], b[0], b[1]);
    }
    bool count(bool ok) const {
        __atomic_fetch_add(ok ? &valid_ : &invalid_, 1u, __ATOMIC_RELAXED);
        return ok;
    }
    void interpolate(const ob::State *from, const ob::State *to, double t, ob::State *out) const {
        if (kind_ == kRealVector) {
            const double *a = xy_of(from, kind_), *b = xy_of(to, kind_);
            double *o = static_cast<ob::RealVectorStateView *>(out)->values;
            for (int i = 0; i < dims_; ++i) o[i] = a[i] + (b[i] - a[i]) * t;
            return;
        }
        const auto *cf = static_cast<const ob::CompoundState *>(from);
        const auto *ct = static_cast<const ob::CompoundState *>(to);
        auto *co = static_cast<ob::CompoundState *>(out);
        const double *a = static_cast<const ob::RealVectorStateView *>(cf->components[0])->values;
        const double *b = static_cast<const ob::RealVectorStateView *>(ct->components[0])->values;
        double *o = static_cast<ob::RealVectorStateView *>(co->components[0])->values;
        for (int i = 0; i < 2; ++i) o[i] = a[i] + (b[i] - a[i]) * t;
        const double ya = static_cast<const ob::SO2StateView *>(cf->components[1])->value;
        const double yb = static_cast<const ob::SO2StateView *>(ct->components[1])->value;
        double &yo = static_cast<ob::SO2StateView *>(co->components[1])->value;
        double diff = yb - ya;
        if (std::fabs(diff) <= M_PI) {
            yo = ya + diff * t;
        } else {  // the shorter way round, wrapped back into [-pi, pi]
            diff = diff > 0.0 ? 2.0 * M_PI - diff : -2.0 * M_PI - diff;
            yo = ya - diff * t;
            if (yo > M_PI) yo -= 2.0 * M_PI;
            else if (yo < -M_PI) yo += 2.0 * M_PI;
        }
    }

    std::shared_ptr<GridWalk> grid_;
    int kind_;
    int dims_;
};

std::shared_ptr<GuidanceTable> make_table(const bp::object &cells, const bp::object &cum,
                                          long n, long w, long h, double ox, double oy,
                                          double res) {
    if (n < 1) throw std::invalid_argument("guidance table needs at least one cell");
    if (w < 1 || h < 1 || !(res > 0.0))
        throw std::invalid_argument("guidance table needs a grid of >= 1 x 1 cells");
    auto t = std::make_shared<GuidanceTable>();
    t->cells = copy_buffer<std::int64_t>(cells, (std::size_t)n, "cells");
    t->cum = copy_buffer<double>(cum, (std::size_t)n, "weights");
    for (std::size_t i = 0; i < t->cells.size(); ++i) {
        if (t->cells[i] < 0 || t->cells[i] >= (std::int64_t)w * h)
            throw std::invalid_argument("guidance table cell outside the grid");
        if (!(t->cum[i] > (i ? t->cum[i - 1] : 0.0)) || !std::isfinite(t->cum[i]))
            throw std::invalid_argument("guidance weights must be positive and finite");
    }
    t->w = w; t->ox = ox; t->oy = oy; t->res = res;
    return t;
}

std::shared_ptr<GuidedSampler> make_sampler(int kind, int dims, const bp::object &low,
                                            const bp::object &high, double bias,
                                            unsigned long long seed,
                                            std::shared_ptr<ob::StateSampler> fallback,
                                            std::shared_ptr<SampleCounters> counters) {
    std::vector<double> lo{bp::stl_input_iterator<double>(low), bp::stl_input_iterator<double>()};
    std::vector<double> hi{bp::stl_input_iterator<double>(high), bp::stl_input_iterator<double>()};
    return std::make_shared<GuidedSampler>(kind, dims, lo, hi, bias, seed, std::move(fallback),
                                           std::move(counters));
}

void sampler_set_guidance(GuidedSampler &s, std::shared_ptr<GuidanceTable> t, bool final) {
    s.set_guidance(std::move(t), final);
}

void sampler_set_refresh(GuidedSampler &s, const bp::object &fn, long every_pending,
                         long every_ready, bool after_map) {
    if (!PyCallable_Check(fn.ptr())) throw std::invalid_argument("refresh must be callable");
    s.set_refresh(fn.ptr(), every_pending, every_ready, after_map);
}

// least_cost_route(cost, h, w, s_row, s_col, g_row, g_col, diagonal): the route of
// route_search.hpp as (bytes of int64 (row, col) pairs, start to goal; its cost), or None when
// there is none. The float64 cost buffer (C order, h * w) is read in place, with the
// interpreter lock released during the search (the planner's threads go on meanwhile).
struct BufferView {  // a Py_buffer released on every way out of the scope
    Py_buffer view{};
    bool held = false;
    ~BufferView() {
        if (held) PyBuffer_Release(&view);
    }
};

// Native float64 in the buffer protocol's format codes: "d", or with a byte order that is
// this machine's ("@", "=", and "<" on little-endian hosts).
inline bool native_double(const char *fmt) {
    if (fmt == nullptr) return false;
    const std::string f(fmt);
    const std::uint16_t probe = 1;
    const bool little = *reinterpret_cast<const std::uint8_t *>(&probe) == 1;
    return f == "d" || f == "@d" || f == "=d" || (little ? f == "<d" : f == ">d");
}

bp::object py_least_cost_route(const bp::object &cost, long h, long w, long sr, long sc, long gr,
                               long gc, bool diagonal) {
    if (h < 1 || w < 1) throw std::invalid_argument("route grid must have at least 1 x 1 cells");
    if (h > std::numeric_limits<std::int32_t>::max() / w)
        throw std::invalid_argument("route grid has more cells than a search can index");
    if (sr < 0 || sr >= h || sc < 0 || sc >= w || gr < 0 || gr >= h || gc < 0 || gc >= w)
        throw std::invalid_argument("route start or goal lies outside the grid");
    BufferView buf;
    if (PyObject_GetBuffer(cost.ptr(), &buf.view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0)
        bp::throw_error_already_set();
    buf.held = true;
    if (buf.view.itemsize != 8 || !native_double(buf.view.format) ||
        buf.view.len != (Py_ssize_t)(h * w) * 8)
        throw std::invalid_argument("route costs must be h x w float64 values");
    std::vector<std::int64_t> route;
    double total = 0.0;
    std::string err;
    bool no_memory = false;
    PyThreadState *ts = PyEval_SaveThread();  // nothing below may throw past the restore
    try {
        route = least_cost_route(static_cast<const double *>(buf.view.buf), h, w, sr * w + sc,
                                 gr * w + gc, diagonal, &total);
    } catch (const std::bad_alloc &) {
        no_memory = true;
    } catch (const std::exception &e) {
        err = e.what();
    } catch (...) {
        err = "route search failed";
    }
    PyEval_RestoreThread(ts);
    if (no_memory) {
        PyErr_NoMemory();
        bp::throw_error_already_set();
    }
    if (!err.empty()) throw std::invalid_argument(err);
    if (route.empty()) return bp::object();
    std::vector<std::int64_t> pairs(2 * route.size());
    for (std::size_t i = 0; i < route.size(); ++i) {
        pairs[2 * i] = route[i] / w;
        pairs[2 * i + 1] = route[i] % w;
    }
    PyObject *out = PyBytes_FromStringAndSize(reinterpret_cast<const char *>(pairs.data()),
                                              (Py_ssize_t)(pairs.size() * sizeof(std::int64_t)));
    if (out == nullptr) bp::throw_error_already_set();
    return bp::make_tuple(bp::object(bp::handle<>(out)), total);
}

// install_plane_nearest(planner, bias, range, lox, loy, hix, hiy): give an og.RRT that
// is not set up yet a PlaneNearest (plane_nearest.hpp) in place of OMPL's default structure.
// The caller has just set the planner's goal bias to `bias` and its range to `range` through
// the wheel's bindings; the member is found from them. False (the planner untouched) when it
// is not found exactly once.
bool py_install_plane_nearest(const bp::object &planner, double bias, double range, double lox,
                              double loy, double hix, double hiy) {
    ompl::geometric::RRT *p = bp::extract<ompl::geometric::RRT *>(planner);
    auto nearest = std::make_shared<PlaneNearest>(lox, loy, hix, hiy);
    const long off = rrt_nearest_slot(p, bias, range, 1024);
    if (off < 0) return false;
    using Slot = std::shared_ptr<ompl::NearestNeighbors<RRTMotion *>>;
    auto *slot = reinterpret_cast<Slot *>(reinterpret_cast<unsigned char *>(p) + off);
    *slot = std::move(nearest);
    return true;
}

void translate_invalid_argument(const std::invalid_argument &e) {
    PyErr_SetString(PyExc_ValueError, e.what());
}

}  // namespace lwplan

BOOST_PYTHON_MODULE(_native) {
    using namespace lwplan;
    bp::register_exception_translator<std::invalid_argument>(&translate_invalid_argument);
    bp::scope().attr("LAYOUT_SIZES") = bp::make_tuple(
        sizeof(ob::StateValidityChecker), sizeof(ob::MotionValidator),
        sizeof(ob::StateValidityCheckerSpecs));

    bp::def("least_cost_route", &py_least_cost_route);
    bp::def("install_plane_nearest", &py_install_plane_nearest);

    bp::class_<GridWalk, std::shared_ptr<GridWalk>, boost::noncopyable>("Grid", bp::no_init)
        .def("__init__", bp::make_constructor(&make_grid))
        .def("point_free", &GridWalk::point_free)
        .def("first_hit", &py_first_hit)
        .def("clearance_at", &GridWalk::clearance_at)
        .def_readonly("skips", &GridWalk::skips)
        .def_readonly("block", &GridWalk::k);

    bp::class_<GuidanceTable, std::shared_ptr<GuidanceTable>, boost::noncopyable>(
        "GuidanceTable", bp::no_init)
        .def("__init__", bp::make_constructor(&make_table));

    bp::class_<SampleCounters, std::shared_ptr<SampleCounters>, boost::noncopyable>(
        "SampleCounters")
        .add_property("drawn", +[](const SampleCounters &c) { return c.drawn.load(); })
        .add_property("guided", +[](const SampleCounters &c) { return c.guided.load(); })
        .add_property("near", +[](const SampleCounters &c) { return c.near.load(); });

    bp::class_<GuidedSampler, std::shared_ptr<GuidedSampler>, bp::bases<ob::StateSampler>,
               boost::noncopyable>("GuidedSampler", bp::no_init)
        .def("__init__", bp::make_constructor(&make_sampler))
        .def("set_guidance", &sampler_set_guidance,
             (bp::arg("table"), bp::arg("final") = true))
        .def("set_informed", &GuidedSampler::set_informed)
        .def("set_refresh", &sampler_set_refresh)

        .add_property("has_guidance", &GuidedSampler::has_guidance)
        .add_property("cost", &GuidedSampler::cost);

    bp::class_<GuidedPathLength, std::shared_ptr<GuidedPathLength>,
               bp::bases<ob::OptimizationObjective>, boost::noncopyable>(
        "GuidedPathLength",
        bp::init<std::shared_ptr<ob::SpaceInformation>, int, double, double>());

    bp::class_<GridChecker, std::shared_ptr<GridChecker>, bp::bases<ob::StateValidityChecker>,
               boost::noncopyable>(
        "GridChecker", bp::init<std::shared_ptr<GridWalk>, int, bp::optional<double>>())
        .add_property("kind", &GridChecker::kind)
        .add_property("margin", &GridChecker::margin)
        .add_property("native_grid", &GridChecker::grid);

    bp::class_<SegmentValidator, std::shared_ptr<SegmentValidator>,
               bp::bases<ob::MotionValidator>, boost::noncopyable>(
        "SegmentValidator", bp::init<std::shared_ptr<GridWalk>, int, int>())
        .add_property("valid_count", &SegmentValidator::valid_count)
        .add_property("invalid_count", &SegmentValidator::invalid_count)
        .add_property("checked", &SegmentValidator::checked_count)
        .add_property("invalid", &SegmentValidator::invalid_count)
        .def("valid_fraction", &SegmentValidator::valid_fraction)
        .def("reset_counts", &SegmentValidator::reset_counts);
}
