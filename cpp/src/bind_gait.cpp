// nanobind part of echinus._core for gait.hpp: the law's parameters and state and one step of it (the
// C++ side of the bit-equality tests against echinus.control.gait).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <utility>
#include <vector>

#include "convert.hpp"
#include "echinus/gait.hpp"

using namespace echinus;
using namespace echinus::py;

void bind_gait(nb::module_& m) {
    using GParams = gait::Params<double>;
    using GState = gait::State<double>;
    nb::enum_<gait::Law>(m, "GaitLaw").value("paper", gait::Law::paper).value("omni", gait::Law::omni);
    nb::class_<GParams>(m, "GaitParams")
        .def("__init__",
             [](GParams* g, double alpha, double beta, double speed, double stall_time, double kick_duration,
                double kick_angle, gait::Law law, double drift_gain, double steer_max, double still_distance,
                int dead_stalls, int escape_kicks, double escape_gain, double escape_angle, double escape_duration,
                double escape_retract, double traverse_grade, double traverse_rate, double traverse_switch,
                double traverse_filter, double leg_min, double leg_max) {
                 if (dead_stalls < 0 || dead_stalls > 255) throw nb::value_error("dead_stalls must be in [0, 255]");
                 if (escape_kicks < 0 || escape_kicks > 255) throw nb::value_error("escape_kicks must be in [0, 255]");
                 new (g) GParams{alpha, beta, speed, stall_time, kick_duration, kick_angle, law,
                                 drift_gain, steer_max, still_distance, static_cast<unsigned char>(dead_stalls),
                                 static_cast<unsigned char>(escape_kicks), escape_gain, escape_angle,
                                 escape_duration, escape_retract, traverse_grade, traverse_rate, traverse_switch,
                                 traverse_filter, leg_min, leg_max};
             },
             nb::arg("alpha"), nb::arg("beta"), nb::arg("speed"), nb::arg("stall_time"), nb::arg("kick_duration"),
             nb::arg("kick_angle"), nb::arg("law"), nb::arg("drift_gain"), nb::arg("steer_max"),
             nb::arg("still_distance"), nb::arg("dead_stalls") = 0, nb::arg("escape_kicks") = 0,
             nb::arg("escape_gain") = 1.0, nb::arg("escape_angle") = 1.5707963267948966,
             nb::arg("escape_duration") = 4.0, nb::arg("escape_retract") = 0.0, nb::arg("traverse_grade") = 0.0,
             nb::arg("traverse_rate") = 0.5235987755982988, nb::arg("traverse_switch") = 1.7453292519943295,
             nb::arg("traverse_filter") = 2.0, nb::arg("leg_min") = defaults::robot_leg_length_min,
             nb::arg("leg_max") = defaults::robot_leg_length_max)
        .def_rw("alpha", &GParams::alpha)
        .def_rw("beta", &GParams::beta)
        .def_rw("speed", &GParams::speed)
        .def_rw("stall_time", &GParams::stall_time)
        .def_rw("kick_duration", &GParams::kick_duration)
        .def_rw("kick_angle", &GParams::kick_angle)
        .def_rw("law", &GParams::law)
        .def_rw("drift_gain", &GParams::drift_gain)
        .def_rw("steer_max", &GParams::steer_max)
        .def_rw("still_distance", &GParams::still_distance)
        .def_rw("dead_stalls", &GParams::dead_stalls)
        .def_rw("escape_kicks", &GParams::escape_kicks)
        .def_rw("escape_gain", &GParams::escape_gain)
        .def_rw("escape_angle", &GParams::escape_angle)
        .def_rw("escape_duration", &GParams::escape_duration)
        .def_rw("escape_retract", &GParams::escape_retract)
        .def_rw("traverse_grade", &GParams::traverse_grade)
        .def_rw("traverse_rate", &GParams::traverse_rate)
        .def_rw("traverse_switch", &GParams::traverse_switch)
        .def_rw("traverse_filter", &GParams::traverse_filter)
        .def_rw("leg_min", &GParams::leg_min)
        .def_rw("leg_max", &GParams::leg_max)
        .def("valid", [](const GParams& g) { return gait::params_valid(g); });
    nb::class_<GState>(m, "GaitState")
        .def("__init__", [](GState* g) { new (g) GState(); gait::reset_state(*g); })
        .def("__copy__", [](const GState& g) { return GState(g); })
        .def_rw("pattern", &GState::pattern)
        .def_rw("still_time", &GState::still_time)
        .def_rw("kick_time", &GState::kick_time)
        .def_rw("sign", &GState::sign)
        .def_rw("progress", &GState::progress)
        .def_rw("fails", &GState::fails)
        .def_rw("escape", &GState::escape)
        .def_rw("trav", &GState::trav)
        .def_prop_ro("ground", [](const GState& g) {
            std::vector<double> b(g.ground, g.ground + 3);
            return make_array(std::move(b), {static_cast<size_t>(3)});
        }, nb::rv_policy::automatic)
        .def_prop_ro("blame", [](const GState& g) {
            std::vector<double> b(g.blame, g.blame + gait::kMaxLegs);
            return make_array(std::move(b), {static_cast<size_t>(gait::kMaxLegs)});
        }, nb::rv_policy::automatic);
    m.def("gait_step", [](GState& st, const GParams& p, const CArr& dirs, const CArr& q, double psi, double dt) {
        if (dirs.ndim() != 2 || dirs.shape(1) != 3) throw nb::value_error("dirs must be (N, 3)");
        check_len(q, 4, "q");
        const size_t n = dirs.shape(0);
        std::vector<double> out(n);
        gait::step(st, p, dirs.data(), static_cast<int>(n), q.data(), psi, dt, out.data());
        return make_array(std::move(out), {n});
    });
}
