// nanobind part of echinus._core for the learned policy (echinus/policy.hpp): its parameters and a
// rollout on given attitudes (the C++ side of the bit-equality test against echinus.control.policy).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/vector.h>

#include <optional>
#include <string>
#include <vector>

#include "convert.hpp"
#include "echinus/policy.hpp"

namespace nb = nanobind;
using namespace echinus;
using namespace echinus::py;

namespace {
using PParams = policy::Params<double>;
}  // namespace

void bind_policy(nb::module_& m) {
    nb::class_<PParams>(m, "PolicyParams")
        .def("__init__",
             [](PParams* p, const gait::Params<double>& law, double w_law, double gain, double leg_min, double stroke,
                const std::vector<int>& signals, const CArr& a, const CArr& b, const std::vector<double>& mix,
                double kick_hold, double turn_tau, double turn_dead, int turn_route, double start_time,
                double start_dead) {
                 const size_t g = signals.size();
                 if (g < 1 || g > static_cast<size_t>(policy::kMaxSignals))
                     throw nb::value_error("PolicyParams: 1 to 6 signals");
                 if (a.size() != g * policy::kBasis || b.size() != g * policy::kBasis)
                     throw nb::value_error(("PolicyParams: a and b need 16 x " + std::to_string(g) + " values").c_str());
                 if (!mix.empty() && mix.size() != g) throw nb::value_error("PolicyParams: mix needs one value per signal");
                 if (!(stroke > 0.0)) throw nb::value_error("PolicyParams: stroke must be > 0");
                 if (!(kick_hold >= 0.0)) throw nb::value_error("PolicyParams: kick_hold must be >= 0");
                 if (!(turn_tau >= 0.0)) throw nb::value_error("PolicyParams: turn_tau must be >= 0");
                 if (!(turn_dead >= 0.0)) throw nb::value_error("PolicyParams: turn_dead must be >= 0");
                 if (!(start_time >= 0.0)) throw nb::value_error("PolicyParams: start_time must be >= 0");
                 if (!(start_dead >= 0.0)) throw nb::value_error("PolicyParams: start_dead must be >= 0");
                 if (turn_route != 0 && turn_route != 1)
                     throw nb::value_error("PolicyParams: turn_route is 0 (the tracker's heading) or 1 (the route's)");
                 new (p) PParams();
                 p->law = law;
                 p->w_law = w_law;
                 p->gain = gain;
                 p->leg_min = leg_min;
                 p->stroke = stroke;
                 p->kick_hold = kick_hold;
                 p->turn_tau = turn_tau;
                 p->turn_dead = turn_dead;
                 p->turn_route = static_cast<unsigned char>(turn_route);
                 p->start_time = start_time;
                 p->start_dead = start_dead;
                 p->n_signals = static_cast<int>(g);
                 for (size_t i = 0; i < g; ++i) {
                     if (signals[i] < 0 || signals[i] > policy::sig_start)
                         throw nb::value_error("PolicyParams: a signal is 0 (one), 1 (uphill), 2 (lateral), 3 (stall), "
                                               "4 (kick), 5 (turn) or 6 (start)");
                     if (signals[i] == policy::sig_start && !(start_time > 0.0))
                         throw nb::value_error("PolicyParams: the start signal needs start_time > 0");
                     if (signals[i] == policy::sig_turn && !(turn_tau > 0.0))
                         throw nb::value_error("PolicyParams: the turn signal needs turn_tau > 0");
                     p->signals[i] = static_cast<unsigned char>(signals[i]);
                     p->mix[i] = mix.empty() ? 0.0 : mix[i];
                 }
                 for (size_t i = 0; i < g * policy::kBasis; ++i) {
                     p->a[i] = a.data()[i];
                     p->b[i] = b.data()[i];
                 }
             },
             nb::arg("law"), nb::arg("w_law"), nb::arg("gain"), nb::arg("leg_min"), nb::arg("stroke"),
             nb::arg("signals"), nb::arg("a"), nb::arg("b"), nb::arg("mix") = std::vector<double>(),
             nb::arg("kick_hold") = 0.0, nb::arg("turn_tau") = 0.0, nb::arg("turn_dead") = 0.0, nb::arg("turn_route") = 0,
             nb::arg("start_time") = 0.0, nb::arg("start_dead") = 0.0)
        .def_ro("law", &PParams::law)
        .def_ro("w_law", &PParams::w_law)
        .def_ro("gain", &PParams::gain);

    // The policy from reset on attitudes q (K, 4) at headings (K,), time step dt: speeds (K, n) and the
    // ground estimate (K, 2) (uphill along / across the heading). route (K,), optional: the route's heading
    // handed to set_route before each step (in the heading's frame: the turn and the start signal alike).
    m.def("policy_rollout", [](const PParams& p, const CArr& dirs, const CArr& q, const CArr& heading, double dt,
                               std::optional<CArr> route) {
        const int n = static_cast<int>(dirs.size() / 3);
        if (dirs.size() != 3 * static_cast<size_t>(n) || n < 1 || n > policy::kMaxLegs)
            throw nb::value_error("policy_rollout: dirs must be (N, 3), 1 <= N <= 64");
        const size_t K = heading.size();
        if (q.size() != 4 * K) throw nb::value_error("policy_rollout: q must be (K, 4), one per heading");
        if (route && route->size() != K) throw nb::value_error("policy_rollout: route must be (K,), one per heading");
        auto* u = new std::vector<double>(K * n);
        auto* g = new std::vector<double>(2 * K);
        policy::State<double> st;
        policy::reset_state(st, p);
        for (size_t k = 0; k < K; ++k) {
            if (route) policy::set_route(st, route->data()[k]);
            policy::step(st, p, dirs.data(), n, q.data() + 4 * k, heading.data()[k], dt, u->data() + k * n);
            (*g)[2 * k] = st.slope[0];
            (*g)[2 * k + 1] = st.slope[1];
        }
        nb::capsule ou(u, [](void* x) noexcept { delete static_cast<std::vector<double>*>(x); });
        nb::capsule og(g, [](void* x) noexcept { delete static_cast<std::vector<double>*>(x); });
        size_t su[2] = {K, static_cast<size_t>(n)}, sg[2] = {K, 2};
        return nb::make_tuple(NpArr(u->data(), 2, su, ou), NpArr(g->data(), 2, sg, og));
    }, nb::arg("p"), nb::arg("dirs"), nb::arg("q"), nb::arg("heading"), nb::arg("dt"), nb::arg("route") = nb::none());
}
