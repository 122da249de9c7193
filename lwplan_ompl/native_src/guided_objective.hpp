// Path length for guided planners of the BIT* family, in C++.
//
// BIT*, ABIT* and EIT* take their informed sampler from the objective. OMPL's path-length
// objective hands them its direct informed sampler, which never sees a custom state sampler;
// an objective that keeps OptimizationObjective's allocInformedStateSampler gives them OMPL's
// rejection sampler over the space's (guided) sampler instead. This objective is such a one:
// costs are Euclidean lengths in RealVector spaces (what OMPL's path-length objective computes
// there), with the path-length heuristics (cost to go: the distance to the goal point; motion
// heuristic: the distance), so the planners keep their informed ordering. Built from Python the
// same objective (lwplan_ompl.planners.guided_objective) costs a Python call per cost; this one
// none.
#pragma once

#include <cmath>
#include <memory>
#include <stdexcept>

#include "ompl_layout.hpp"

namespace lwplan {

class GuidedPathLength : public ompl::base::OptimizationObjective {
  public:
    GuidedPathLength(std::shared_ptr<ompl::base::SpaceInformation> si, int dims, double gx,
                     double gy)
        : ompl::base::OptimizationObjective(std::move(si)), dims_(dims), gx_(gx), gy_(gy) {
        if (dims_ < 2) throw std::invalid_argument("a RealVector space needs >= 2 dimensions");
        if (!std::isfinite(gx_) || !std::isfinite(gy_))
            throw std::invalid_argument("the goal must be a finite (x, y)");
        description_ = "Guided path length";
        const double x = gx_, y = gy_;
        costToGoFn_ = [x, y](const ompl::base::State *s, const ompl::base::Goal *) {
            const double *v = static_cast<const ompl::base::RealVectorStateView *>(s)->values;
            return ompl::base::Cost(std::hypot(v[0] - x, v[1] - y));
        };
    }
    ompl::base::Cost stateCost(const ompl::base::State *) const override {
        return ompl::base::Cost(0.0);
    }
    ompl::base::Cost motionCost(const ompl::base::State *a,
                                const ompl::base::State *b) const override {
        return ompl::base::Cost(distance(a, b));
    }
    ompl::base::Cost motionCostHeuristic(const ompl::base::State *a,
                                         const ompl::base::State *b) const override {
        return ompl::base::Cost(distance(a, b));
    }

  private:
    double distance(const ompl::base::State *a, const ompl::base::State *b) const {
        const double *u = static_cast<const ompl::base::RealVectorStateView *>(a)->values;
        const double *v = static_cast<const ompl::base::RealVectorStateView *>(b)->values;
        double sum = 0.0;
        for (int i = 0; i < dims_; ++i) {
            const double d = u[i] - v[i];
            sum += d * d;
        }
        return std::sqrt(sum);
    }

    int dims_;
    double gx_, gy_;
};

}  // namespace lwplan
