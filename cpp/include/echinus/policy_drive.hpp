// echinus/policy_drive.hpp -- the learned policy (policy.hpp) behind the compiled loop's Drive interface:
// a controller alternative to loop::GaitDrive (docs/learning.md). Kicks and the yaw alignment act on the
// law underneath exactly as GaitDrive's do on the law.
#pragma once

#include <vector>

#include "echinus/engine.hpp"
#include "echinus/policy.hpp"

namespace echinus {
namespace loop {

class PolicyDrive final : public Drive {
  public:
    PolicyDrive(const policy::Params<double>& p, const double* dirs, int n) : p_(p), dirs_(dirs, dirs + 3 * n), n_(n) {
        policy::reset_state(st_, p_);
    }
    void tick(Plant& plant, const double q[4], double heading, double tick_dt, long steps, double* u) override {
        // the turn signal in the camera's frame (a new yaw estimate is no turn); the start signal's gap in the
        // heading's frame
        if (have_route_) policy::set_route(st_, route_, aligned_ ? route_ + yaw_ : route_);
        policy::step(st_, p_, dirs_.data(), n_, q, aligned_ ? heading + yaw_ : heading, tick_dt, u);
        plant.step(u, steps);
    }
    void route(double psi) override {
        route_ = psi;
        have_route_ = true;
    }
    void align(double yaw) override {
        yaw_ = yaw;
        aligned_ = true;
    }
    void kick(double duration) override { kick_law(st_.law, p_.law, duration); }
    // The policy's slope signals of its last call (its plane of the three lowest estimated feet: the rise
    // along and to the left of its heading; 0 before the first call).
    bool ground(double x[2]) const override {
        x[0] = st_.slope[0];
        x[1] = st_.slope[1];
        return true;
    }
    policy::State<double>& state() { return st_; }

  private:
    policy::Params<double> p_;
    policy::State<double> st_;
    std::vector<double> dirs_;
    int n_;
    double yaw_ = 0.0;
    bool aligned_ = false;
    double route_ = 0.0;
    bool have_route_ = false;
};

}  // namespace loop
}  // namespace echinus
