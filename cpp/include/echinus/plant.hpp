// Python twin: echinus.sim.plant (the Plant protocol: what the loops use of a plant).
// echinus/plant.hpp -- the compiled loop's plant interface and the echinus World behind it.
#pragma once

#include "echinus/math.hpp"
#include "echinus/world.hpp"

namespace echinus {
namespace loop {

// What the loop reads from a plant after each tick.
struct PlantView {
    Vec3 position;
    Quat orientation;
    double time;
    const double* leg_lengths;
};

// A plant: the echinus World, MuJoCo (a Python object behind a trampoline in bind_engine.cpp), ...
class Plant {
  public:
    virtual ~Plant() = default;
    virtual void step(const double* speeds, long n) = 0;
    virtual PlantView view() = 0;
    virtual void apply_impulse(Vec3 impulse, Vec3 angular_impulse) = 0;
    virtual void set_external_wrench(Vec3 force, Vec3 torque) = 0;
    // A leg fault (echinus.sim.faults): leg moves at factor x its command, stalls above force_limit [N].
    virtual void set_leg_fault(int leg, double factor, double force_limit) = 0;
};

class WorldPlant final : public Plant {
  public:
    explicit WorldPlant(World& w) : w_(&w) {}
    void step(const double* u, long n) override { w_->step(u, n); }
    PlantView view() override {
        const State& s = w_->state();
        return {s.position, s.orientation, s.time, w_->leg_lengths().data()};
    }
    void apply_impulse(Vec3 j, Vec3 h) override { w_->apply_impulse(j, h); }
    void set_external_wrench(Vec3 f, Vec3 t) override { w_->set_external_wrench(f, t); }
    void set_leg_fault(int leg, double factor, double force_limit) override {
        if (leg >= 0 && leg < w_->robot().n_legs()) w_->set_leg_fault(leg, factor, force_limit);
    }
    World& world() { return *w_; }

  private:
    World* w_;
};

}  // namespace loop
}  // namespace echinus
