// Our own declarations of the few OMPL 1.7.0 classes the compiled checks derive from or read.
//
// No OMPL header ships for the 1.7.0 wheel, so the classes below are written here from OMPL's
// documented 1.7.0 interface: the same namespaces and names (boost.python finds the wheel's
// Python classes by the type's name), the same virtual functions in the same order (the wheel's
// planners call them through the vtable) and the same data members (the wheel's inline
// accessors read them at fixed offsets). Nothing else of OMPL is declared. The layout is checked
// against the loaded library at import (lwplan_ompl/native.py: a virtual call through each
// type, the motion counters and the checker's specs read back through the wheel's own
// bindings), so a mismatch falls back to the Python checks instead of calling the wrong slot.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace ompl {
namespace control {
class Control;  // only named in a signature
}
namespace base {

class SpaceInformation;  // only ever held by pointer
class StateSpace;        // only ever held by pointer
class Goal;              // only ever held by pointer
class ProblemDefinition;
class InformedSampler;

// A state: polymorphic (virtual destructor), no data of its own.
class State {
  public:
    State(const State &) = delete;
    State &operator=(const State &) = delete;

  protected:
    State() = default;
    virtual ~State() = default;
};

// RealVectorStateSpace::StateType and SO2StateSpace::StateType, as far as we read them.
struct RealVectorStateView : State {
    double *values;
};
struct SO2StateView : State {
    double value;
};

// A compound state (SE2 = RealVector(2) then SO2): an array of component pointers.
class CompoundState : public State {
  public:
    State **components;
};

struct StateValidityCheckerSpecs {
    enum ClearanceComputationType { NONE = 0, EXACT, APPROXIMATE, BOUNDED_APPROXIMATE };
    ClearanceComputationType clearanceComputationType{NONE};
    bool hasValidDirectionComputation{false};
};

// Virtual slots in 1.7.0's order: destructor, isValid(s), isValid(s, dist),
// isValid(s, dist, validState, available), clearance(s), clearance(s, validState, available),
// operator==.
class StateValidityChecker {
  public:
    explicit StateValidityChecker(SpaceInformation *si) : si_(si) {}
    virtual ~StateValidityChecker() = default;
    virtual bool isValid(const State *state) const = 0;
    virtual bool isValid(const State *state, double &dist) const {
        dist = clearance(state);
        return isValid(state);
    }
    virtual bool isValid(const State *state, double &dist, State *validState,
                         bool &validStateAvailable) const {
        dist = clearance(state, validState, validStateAvailable);
        return isValid(state);
    }
    virtual double clearance(const State *) const { return 0.0; }
    virtual double clearance(const State *state, State *, bool &validStateAvailable) const {
        validStateAvailable = false;
        return clearance(state);
    }
    virtual bool operator==(const StateValidityChecker &) const { return false; }

  protected:
    SpaceInformation *si_;
    StateValidityCheckerSpecs specs_;
};

// Virtual slots: destructor, checkMotion(s1, s2), checkMotion(s1, s2, lastValid).
class MotionValidator {
  public:
    explicit MotionValidator(SpaceInformation *si) : si_(si), valid_(0), invalid_(0) {}
    virtual ~MotionValidator() = default;
    virtual bool checkMotion(const State *s1, const State *s2) const = 0;
    virtual bool checkMotion(const State *s1, const State *s2,
                             std::pair<State *, double> &lastValid) const = 0;

  protected:
    SpaceInformation *si_;
    mutable unsigned int valid_;
    mutable unsigned int invalid_;
};

// ompl::RNG's data members (seed, Mersenne twister, two distributions, a shared pointer), so that
// a StateSampler below has 1.7.0's size and member offsets; nothing outside a sampler's own code
// reads them, and the compiled sampler draws from a generator of its own.
struct RngLayout {
    std::uint_fast32_t localSeed_{0};
    std::mt19937 generator_;
    std::uniform_real_distribution<> uniDist_{0, 1};
    std::normal_distribution<> normalDist_{0, 1};
    std::shared_ptr<void> sphericalDataPtr_;
};

// Virtual slots: destructor, sampleUniform, sampleUniformNear, sampleGaussian.
class StateSampler {
  public:
    StateSampler(const StateSampler &) = delete;
    StateSampler &operator=(const StateSampler &) = delete;
    explicit StateSampler(const StateSpace *space) : space_(space) {}
    virtual ~StateSampler() = default;
    virtual void sampleUniform(State *state) = 0;
    virtual void sampleUniformNear(State *state, const State *near, double distance) = 0;
    virtual void sampleGaussian(State *state, const State *mean, double stdDev) = 0;

  protected:
    const StateSpace *space_;
    RngLayout rng_;
};

// A cost: one double, passed by value (trivially copyable, as OMPL's).
class Cost {
  public:
    explicit Cost(double v = 0.0) : v_(v) {}
    double value() const { return v_; }

  private:
    double v_;
};

using CostToGoHeuristic = std::function<Cost(const State *, const Goal *)>;

// Virtual slots in 1.7.0's order. The constructor and every non-pure virtual are defined in the
// wheel's libompl (exported), which a subclass here links and inherits.
class OptimizationObjective {
  public:
    OptimizationObjective(const OptimizationObjective &) = delete;
    OptimizationObjective &operator=(const OptimizationObjective &) = delete;
    explicit OptimizationObjective(std::shared_ptr<SpaceInformation> si);
    virtual ~OptimizationObjective() = default;
    virtual bool isSatisfied(Cost c) const;
    virtual bool isCostBetterThan(Cost c1, Cost c2) const;
    virtual bool isCostEquivalentTo(Cost c1, Cost c2) const;
    virtual bool isFinite(Cost cost) const;
    virtual Cost betterCost(Cost c1, Cost c2) const;
    virtual Cost stateCost(const State *s) const = 0;
    virtual Cost motionCost(const State *s1, const State *s2) const = 0;
    virtual Cost controlCost(const control::Control *c, unsigned int steps) const;
    virtual Cost combineCosts(Cost c1, Cost c2) const;
    virtual Cost subtractCosts(Cost c1, Cost c2) const;
    virtual Cost identityCost() const;
    virtual Cost infiniteCost() const;
    virtual Cost initialCost(const State *s) const;
    virtual Cost terminalCost(const State *s) const;
    virtual bool isSymmetric() const;
    virtual Cost averageStateCost(unsigned int numStates) const;
    virtual Cost motionCostHeuristic(const State *s1, const State *s2) const;
    virtual Cost motionCostBestEstimate(const State *s1, const State *s2) const;
    virtual std::shared_ptr<InformedSampler> allocInformedStateSampler(
        const std::shared_ptr<ProblemDefinition> &probDefn, unsigned int maxNumberCalls) const;
    virtual void print(std::ostream &out) const;

  protected:
    std::shared_ptr<SpaceInformation> si_;
    std::string description_;
    Cost threshold_;
    CostToGoHeuristic costToGoFn_;
};

}  // namespace base

// The nearest-neighbour interface OMPL's planners keep their trees in (datastructures/
// NearestNeighbors.h in 1.7.0): the virtual functions in their order, the distance as the one
// data member. PlaneNearest (plane_nearest.hpp) implements it for RRT's motions.
template <typename T>
class NearestNeighbors {
  public:
    using DistanceFunction = std::function<double(const T &, const T &)>;
    NearestNeighbors() = default;
    NearestNeighbors(const NearestNeighbors &) = delete;
    NearestNeighbors &operator=(const NearestNeighbors &) = delete;
    virtual ~NearestNeighbors() = default;
    virtual void setDistanceFunction(const DistanceFunction &fn) { distFun_ = fn; }
    virtual bool reportsSortedResults() const = 0;
    virtual void clear() = 0;
    virtual void add(const T &data) = 0;
    virtual void add(const std::vector<T> &data) {
        for (const T &d : data) add(d);
    }
    virtual bool remove(const T &data) = 0;
    virtual T nearest(const T &data) const = 0;
    virtual void nearestK(const T &data, std::size_t k, std::vector<T> &nbh) const = 0;
    virtual void nearestR(const T &data, double radius, std::vector<T> &nbh) const = 0;
    virtual std::size_t size() const = 0;
    virtual void list(std::vector<T> &data) const = 0;

  protected:
    DistanceFunction distFun_;
};

namespace geometric {
// Only named: boost.python finds the wheel's planner object by this name, and RRT's motions
// are only handled by pointer (their layout: plane_nearest.hpp).
class RRT {
  public:
    class Motion;
    RRT() = delete;
};
}  // namespace geometric
}  // namespace ompl
