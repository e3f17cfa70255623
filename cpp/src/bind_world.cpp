// nanobind part of echinus._core for world.hpp: the World (and what builds it: robot.hpp's Robot,
// contact.hpp's ContactParams) and the Batch of worlds on a thread pool (thread_pool.hpp).
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "convert.hpp"
#include "echinus/contact.hpp"
#include "echinus/gait.hpp"
#include "echinus/engine.hpp"
#include "echinus/robot.hpp"
#include "echinus/thread_pool.hpp"
#include "echinus/world.hpp"

using namespace echinus;
using namespace echinus::py;

using GParams = gait::Params<double>;
using GState = gait::State<double>;

// bind_engine.cpp: the law at a fixed heading on a plant (World.run_gait, run_gait_plant).
nb::dict run_gait_ticks(loop::Plant& plant, bool release_gil, GState& st, const GParams& p, const CArr& dirs, int n,
                        double heading, double tick_dt, long steps, long ticks, nb::object att_err);

namespace {

// Steps per GIL release in World.step: ~10 ms of stepping, so a signal is seen quickly at no measurable cost.
constexpr long kStepChunk = 1L << 14;
// Most steps one call may ask for (World.MAX_STEPS in Python): ~1e4 s simulated at dt = 5e-4 s.
constexpr long kMaxSteps = 1L << 28;

void check_steps(long n) {
    if (n < 0 || n > kMaxSteps)
        throw nb::value_error(("n = " + std::to_string(n) + " is outside the allowed range [0, " +
                               std::to_string(kMaxSteps) + "] steps").c_str());
}

NpArr legs_out(const LineVec<double>& v) { return make_array(std::vector<double>(v.begin(), v.end()), {v.size()}); }

NpArr forces_out(const LineVec<Vec3>& f) {
    std::vector<double> out(f.size() * 3);
    for (size_t i = 0; i < f.size(); ++i) { out[3 * i] = f[i].x; out[3 * i + 1] = f[i].y; out[3 * i + 2] = f[i].z; }
    return make_array(std::move(out), {f.size(), 3});
}

// One record of the state per command block, for rollouts.
struct Recorder {
    size_t n_legs, rows;
    std::vector<double> t, pos, quat, vel, omega, legs, loads, forces;
    Recorder(size_t rows_, size_t n) : n_legs(n), rows(rows_) {
        t.reserve(rows); pos.reserve(3 * rows); quat.reserve(4 * rows); vel.reserve(3 * rows);
        omega.reserve(3 * rows); legs.reserve(n * rows); loads.reserve(n * rows); forces.reserve(3 * n * rows);
    }
    void record(const World& w) {
        const State& s = w.state();
        t.push_back(s.time);
        for (double x : {s.position.x, s.position.y, s.position.z}) pos.push_back(x);
        for (double x : {s.orientation.w, s.orientation.x, s.orientation.y, s.orientation.z}) quat.push_back(x);
        for (double x : {s.velocity.x, s.velocity.y, s.velocity.z}) vel.push_back(x);
        for (double x : {s.angular_velocity.x, s.angular_velocity.y, s.angular_velocity.z}) omega.push_back(x);
        for (double x : w.leg_lengths()) legs.push_back(x);
        for (double x : w.leg_loads()) loads.push_back(x);
        for (const Vec3& f : w.contact_forces()) { forces.push_back(f.x); forces.push_back(f.y); forces.push_back(f.z); }
    }
    nb::dict to_dict() {
        nb::dict d;
        const size_t m = t.size();
        d["time"] = make_array(std::move(t), {m});
        d["position"] = make_array(std::move(pos), {m, 3});
        d["orientation"] = make_array(std::move(quat), {m, 4});
        d["velocity"] = make_array(std::move(vel), {m, 3});
        d["angular_velocity"] = make_array(std::move(omega), {m, 3});
        d["leg_lengths"] = make_array(std::move(legs), {m, n_legs});
        d["leg_loads"] = make_array(std::move(loads), {m, n_legs});
        d["contact_forces"] = make_array(std::move(forces), {m, n_legs, 3});
        return d;
    }
};

}  // namespace

void bind_world(nb::module_& m) {
    nb::class_<Robot>(m, "Robot")
        .def("__init__",
             [](Robot* r, const CArr& dirs, double leg_min, double leg_max, double foot_radius, double leg_speed,
                double force_limit, double backdrive_force, double backdrive_damping, double mass,
                const CArr& inertia) {
                 if (dirs.ndim() != 2 || dirs.shape(1) != 3) throw nb::value_error("leg directions must be (N, 3)");
                 new (r) Robot();
                 const double* p = dirs.data();
                 for (size_t i = 0; i < dirs.shape(0); ++i) r->dirs.push_back({p[3 * i], p[3 * i + 1], p[3 * i + 2]});
                 r->leg_min = leg_min; r->leg_max = leg_max; r->foot_radius = foot_radius; r->leg_speed = leg_speed;
                 r->force_limit = force_limit; r->backdrive_force = backdrive_force;
                 r->backdrive_damping = backdrive_damping; r->mass = mass; r->inertia = vec3(inertia, "inertia");
             })
        .def_prop_ro("n_legs", &Robot::n_legs);

    nb::class_<ContactParams>(m, "ContactParams")
        .def("__init__", [](ContactParams* c, double k_n, double c_n, double k_s, double c_s, double mu_s) {
            new (c) ContactParams{k_n, c_n, k_s, c_s, mu_s};
        })
        .def_rw("k_n", &ContactParams::k_n)
        .def_rw("c_n", &ContactParams::c_n)
        .def_rw("k_s", &ContactParams::k_s)
        .def_rw("c_s", &ContactParams::c_s)
        .def_rw("mu_s", &ContactParams::mu_s);

    nb::class_<World>(m, "World")
        .def("__init__",
             [](World* w, const Robot& r, const Terrain& t, const ContactParams& c, double dt, const CArr& g,
                bool broad_phase) { new (w) World(r, t, c, dt, vec3(g, "gravity"), broad_phase); },
             nb::arg("robot"), nb::arg("terrain"), nb::arg("contact"), nb::arg("dt"), nb::arg("gravity"),
             nb::arg("broad_phase") = true)
        .def("__copy__", [](const World& w) { return World(w); })
        .def("reset",
             [](World& w, const CArr& pos, const CArr& q, nb::object legs, const CArr& vel, const CArr& omega) {
                 check_len(q, 4, "orientation");
                 const double* qd = q.data();
                 if (legs.is_none()) {
                     w.reset(vec3(pos, "position"), {qd[0], qd[1], qd[2], qd[3]}, nullptr, vec3(vel, "velocity"),
                             vec3(omega, "angular_velocity"));
                 } else {
                     CArr l = nb::cast<CArr>(legs);
                     check_len(l, static_cast<size_t>(w.robot().n_legs()), "leg_lengths");
                     w.reset(vec3(pos, "position"), {qd[0], qd[1], qd[2], qd[3]}, l.data(), vec3(vel, "velocity"),
                             vec3(omega, "angular_velocity"));
                 }
             },
             nb::arg("position"), nb::arg("orientation"), nb::arg("leg_lengths").none(), nb::arg("velocity"),
             nb::arg("angular_velocity"))
        .def("step",
             [](World& w, const CArr& speeds, long n) {
                 // false (nothing stepped) when a speed is not finite: the caller names the entry
                 const size_t nl = static_cast<size_t>(w.robot().n_legs());
                 check_len(speeds, nl, "leg_speeds");
                 check_steps(n);
                 for (size_t i = 0; i < nl; ++i)
                     if (!std::isfinite(speeds.data()[i])) return false;
                 // Big n in chunks, the GIL retaken between them to let Ctrl-C (KeyboardInterrupt) stop it.
                 for (long done = 0; done < n;) {
                     const long k = std::min(kStepChunk, n - done);
                     {
                         nb::gil_scoped_release release;
                         w.step(speeds.data(), k);
                     }
                     done += k;
                     if (done < n && PyErr_CheckSignals() != 0) throw nb::python_error();
                 }
                 return true;
             })
        .def("motion", [](const World& w) {  // (|v| [m/s], |omega| [rad/s]) for the checks around a step
            const State& st = w.state();
            return nb::make_tuple(norm(st.velocity), norm(st.angular_velocity));
        })
        .def("rollout",
             [](World& w, const CArr& commands, long substeps) {
                 const size_t nl = static_cast<size_t>(w.robot().n_legs());
                 if (commands.ndim() != 2 || commands.shape(1) != nl)
                     throw nb::value_error("commands must have shape (T, n_legs)");
                 check_steps(substeps);
                 const size_t T = commands.shape(0);
                 Recorder rec(T, nl);
                 {
                     nb::gil_scoped_release release;
                     for (size_t k = 0; k < T; ++k) {
                         w.step(commands.data() + k * nl, substeps);
                         rec.record(w);
                     }
                 }
                 return rec.to_dict();
             })
        .def("run_gait",
             [](World& w, GState& st, const GParams& p, const CArr& dirs, double heading, long steps_per_tick,
                long ticks, nb::object att_err) {
                 const size_t nl = static_cast<size_t>(w.robot().n_legs());
                 check_len(dirs, 3 * nl, "dirs");
                 loop::WorldPlant plant(w);
                 return run_gait_ticks(plant, true, st, p, dirs, static_cast<int>(nl), heading, steps_per_tick * w.dt(),
                                       steps_per_tick, ticks, att_err);
             },
             nb::arg("state"), nb::arg("params"), nb::arg("dirs"), nb::arg("heading"), nb::arg("steps_per_tick"),
             nb::arg("ticks"), nb::arg("attitude_error").none())
        .def("set_external_wrench",
             [](World& w, const CArr& f, const CArr& t) { w.set_external_wrench(vec3(f, "force"), vec3(t, "torque")); })
        .def("apply_impulse",
             [](World& w, const CArr& j, const CArr& h) { w.apply_impulse(vec3(j, "impulse"), vec3(h, "angular_impulse")); })
        .def("set_leg_fault",
             [](World& w, int leg, double factor, double force_limit) {
                 if (leg < 0 || leg >= w.robot().n_legs()) throw nb::value_error("set_leg_fault: no such leg");
                 w.set_leg_fault(leg, factor, force_limit);
             })
        .def_prop_ro("leg_fault_gains", [](const World& w) { return legs_out(w.leg_fault_gains()); }, nb::rv_policy::automatic)
        .def_prop_ro("leg_force_limits", [](const World& w) { return legs_out(w.leg_force_limits()); }, nb::rv_policy::automatic)
        .def("set_leg_gains",
             [](World& w, const CArr& g) {
                 check_len(g, static_cast<size_t>(w.robot().n_legs()), "leg_gains");
                 w.set_leg_gains(g.data());
             })
        .def_prop_ro("leg_gains", [](const World& w) { return legs_out(w.leg_gains()); }, nb::rv_policy::automatic)
        .def("energy", &World::energy)
        .def_prop_ro("broad_phase", &World::broad_phase)
        .def_prop_ro("candidates", &World::candidates)
        .def_prop_ro("time", [](const World& w) { return w.state().time; })
        .def_prop_ro("dt", &World::dt)
        .def_prop_ro("position", [](const World& w) { return vec_out(w.state().position); }, nb::rv_policy::automatic)
        .def_prop_ro("orientation", [](const World& w) {
            const Quat& q = w.state().orientation;
            return make_array({q.w, q.x, q.y, q.z}, {4});
        }, nb::rv_policy::automatic)
        .def_prop_ro("velocity", [](const World& w) { return vec_out(w.state().velocity); }, nb::rv_policy::automatic)
        .def_prop_ro("angular_velocity", [](const World& w) { return vec_out(w.state().angular_velocity); }, nb::rv_policy::automatic)
        .def_prop_ro("leg_lengths", [](const World& w) { return legs_out(w.leg_lengths()); }, nb::rv_policy::automatic)
        .def_prop_ro("leg_rates", [](const World& w) { return legs_out(w.leg_rates()); }, nb::rv_policy::automatic)
        .def_prop_ro("leg_loads", [](const World& w) { return legs_out(w.leg_loads()); }, nb::rv_policy::automatic)
        .def_prop_ro("contact_forces", [](const World& w) { return forces_out(w.contact_forces()); }, nb::rv_policy::automatic);

    // Many independent worlds stepped together on all cores; world i is exactly a single World.
    struct Batch {
        std::vector<World> worlds;
        std::unique_ptr<ThreadPool> pool;
        ThreadPool& threads(int n) {
            const int want = n <= 0 ? static_cast<int>(std::thread::hardware_concurrency()) : n;
            if (!pool || pool->size() != want) pool = std::make_unique<ThreadPool>(want);
            return *pool;
        }
    };
    nb::class_<Batch>(m, "Batch")
        .def("__init__", [](Batch* b, const std::vector<const World*>& ws) {
            new (b) Batch();
            b->worlds.reserve(ws.size());
            for (const World* w : ws) {
                if (!w) throw nb::type_error("Batch: every entry must be a World");
                if (!b->worlds.empty() && w->robot().n_legs() != b->worlds[0].robot().n_legs())
                    throw nb::value_error("Batch: all worlds need the same number of legs");
                b->worlds.push_back(*w);
            }
        })
        .def_prop_ro("size", [](const Batch& b) { return b.worlds.size(); })
        .def("world", [](const Batch& b, size_t i) {
            if (i >= b.worlds.size()) throw nb::index_error("world index out of range");
            return World(b.worlds[i]);
        })
        .def("set_world", [](Batch& b, size_t i, const World& w) {
            if (i >= b.worlds.size()) throw nb::index_error("world index out of range");
            b.worlds[i] = w;
        })
        .def("step",
             [](Batch& b, const CArr& speeds, long n, int threads) {
                 // false (nothing stepped) when a speed is not finite: the caller names the entry
                 const size_t B = b.worlds.size();
                 if (B == 0) return true;
                 const size_t nl = static_cast<size_t>(b.worlds[0].robot().n_legs());
                 check_len(speeds, B * nl, "leg_speeds (B x n_legs)");
                 for (size_t k = 0; k < B * nl; ++k)
                     if (!std::isfinite(speeds.data()[k])) return false;
                 nb::gil_scoped_release release;
                 b.threads(threads).run(static_cast<int>(B), [&](int i) { b.worlds[i].step(speeds.data() + i * nl, n); });
                 return true;
             })
        .def("run_gait",
             [](Batch& b, std::vector<GState*> states, const GParams& p, const CArr& dirs, const CArr& headings,
                long steps_per_tick, long ticks, long record_every, int threads) {
                 const size_t B = b.worlds.size();
                 if (states.size() != B) throw nb::value_error("one GaitState per world is required");
                 for (const GState* g : states)
                     if (!g) throw nb::type_error("run_gait: every state must be a GaitState");
                 if (ticks < 0 || steps_per_tick < 1) throw nb::value_error("run_gait: ticks >= 0, steps_per_tick >= 1");
                 check_len(headings, B, "headings");
                 if (B == 0) return make_array({}, {0, 0, 3});
                 const size_t nl = static_cast<size_t>(b.worlds[0].robot().n_legs());
                 check_len(dirs, 3 * nl, "dirs");
                 if (record_every < 1) throw nb::value_error("record_every must be >= 1");
                 const size_t R = static_cast<size_t>(ticks / record_every);
                 std::vector<double> out(B * R * 3);
                 {
                     nb::gil_scoped_release release;
                     b.threads(threads).run(static_cast<int>(B), [&](int i) {
                         std::vector<double> scratch(nl);
                         loop::WorldPlant plant(b.worlds[i]);
                         loop::GaitDrive drive(p, dirs.data(), static_cast<int>(nl));
                         drive.state() = *states[i];
                         for (size_t r = 0; r < R; ++r) {
                             loop::gait_ticks(plant, drive, static_cast<int>(nl), headings.data()[i],
                                              steps_per_tick * b.worlds[i].dt(), steps_per_tick, record_every,
                                              nullptr, scratch.data(), loop::Records{});
                             const Vec3 q = b.worlds[i].state().position;
                             double* o = out.data() + (static_cast<size_t>(i) * R + r) * 3;
                             o[0] = q.x; o[1] = q.y; o[2] = q.z;
                         }
                         *states[i] = drive.state();
                     });
                 }
                 return make_array(std::move(out), {B, R, 3});
             },
             nb::arg("states"), nb::arg("params"), nb::arg("dirs"), nb::arg("headings"), nb::arg("steps_per_tick"),
             nb::arg("ticks"), nb::arg("record_every"), nb::arg("threads"))
        .def("positions", [](const Batch& b) {
            std::vector<double> out;
            out.reserve(3 * b.worlds.size());
            for (const World& w : b.worlds) {
                const Vec3 p = w.state().position;
                out.insert(out.end(), {p.x, p.y, p.z});
            }
            return make_array(std::move(out), {b.worlds.size(), 3});
        })
        .def("orientations", [](const Batch& b) {
            std::vector<double> out;
            out.reserve(4 * b.worlds.size());
            for (const World& w : b.worlds) {
                const Quat q = w.state().orientation;
                out.insert(out.end(), {q.w, q.x, q.y, q.z});
            }
            return make_array(std::move(out), {b.worlds.size(), 4});
        })
        .def("leg_lengths", [](const Batch& b) {
            const size_t n = b.worlds.empty() ? 0 : b.worlds[0].leg_lengths().size();
            std::vector<double> out;
            out.reserve(n * b.worlds.size());
            for (const World& w : b.worlds) out.insert(out.end(), w.leg_lengths().begin(), w.leg_lengths().end());
            return make_array(std::move(out), {b.worlds.size(), n});
        });
}
