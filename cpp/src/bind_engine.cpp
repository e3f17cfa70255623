// nanobind part of echinus._core for the compiled closed loop (engine.hpp, through loop.hpp): the Loop
// (an Engine and the arrays it reads and writes), the trampolines that let a Python plant (MuJoCo; the
// plant.hpp interface) or a Python drive (the SIL firmware) sit behind the C++ interfaces, the law at a
// fixed heading on any plant (gait_ticks), and the GIL released while only C++ runs.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <algorithm>
#include <atomic>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "convert.hpp"
#include "echinus/loop.hpp"
#include "echinus/policy_drive.hpp"
#include "echinus/thread_pool.hpp"

using namespace echinus;
using namespace echinus::py;

namespace {

// A Python plant behind loop::Plant: `adapter` has step(u, n), view() -> [t, x, y, z, qw, qx, qy, qz,
// legs...], apply_impulse(j, h), set_external_wrench(f, t) (echinus.control.engine.PlantAdapter).
class PyPlant final : public loop::Plant {
  public:
    PyPlant(nb::object adapter, int n) : obj_(std::move(adapter)), n_(n), buf_(8 + n) {}
    void step(const double* u, long n) override { obj_.attr("step")(copy_out(u, n_), n); }
    loop::PlantView view() override {
        CArr a = nb::cast<CArr>(obj_.attr("view")());
        check_len(a, buf_.size(), "plant view");
        std::copy(a.data(), a.data() + buf_.size(), buf_.begin());
        const double* b = buf_.data();
        return {{b[1], b[2], b[3]}, {b[4], b[5], b[6], b[7]}, b[0], b + 8};
    }
    void apply_impulse(Vec3 j, Vec3 h) override {
        const double a[6] = {j.x, j.y, j.z, h.x, h.y, h.z};
        obj_.attr("apply_impulse")(copy_out(a, 3), copy_out(a + 3, 3));
    }
    void set_external_wrench(Vec3 f, Vec3 t) override {
        const double a[6] = {f.x, f.y, f.z, t.x, t.y, t.z};
        obj_.attr("set_external_wrench")(copy_out(a, 3), copy_out(a + 3, 3));
    }
    void set_leg_fault(int leg, double factor, double force_limit) override {
        obj_.attr("set_leg_fault")(leg, factor, force_limit);
    }

  private:
    nb::object obj_;
    int n_;
    std::vector<double> buf_;
};

// A Python law behind loop::Drive: `drive.tick(q, heading, tick_dt, steps) -> u` steps the plant itself
// (the SIL firmware runs per plant step); `drive.kick(duration)`; `drive.align(yaw)` (the yaw alignment's
// new estimate: the SIL drive sends a YAW_ALIGN frame).
class PyDrive final : public loop::Drive {
  public:
    PyDrive(nb::object drive, int n) : obj_(std::move(drive)), n_(n) {}
    void tick(loop::Plant&, const double q[4], double heading, double tick_dt, long steps, double* u) override {
        CArr a = nb::cast<CArr>(obj_.attr("tick")(copy_out(q, 4), heading, tick_dt, steps));
        check_len(a, static_cast<size_t>(n_), "drive.tick() leg speeds");
        std::copy(a.data(), a.data() + n_, u);
    }
    void kick(double duration) override { obj_.attr("kick")(duration); }
    void align(double yaw) override { obj_.attr("align")(yaw); }

  private:
    nb::object obj_;
    int n_;
};

// One run: the engine plus the arrays it reads and writes (kept alive here).
struct Loop {
    int n;
    loop::Engine eng;
    std::unique_ptr<loop::GaitDrive> gait;
    std::unique_ptr<loop::PolicyDrive> policy;  // set_policy: the learned policy drives instead of the law
    Terrain terrain;
    bool has_terrain = false;
    std::vector<nb::object> keep;  // records, camera draws
    nb::object imu_keep;
    Loop(int n_legs, double tick, long steps, double tick_dt, long n_max, double heading0)
        : n(n_legs), eng(n_legs, tick, steps, tick_dt, n_max, heading0) {}

    int run_world(World& w) {
        if (!gait) throw nb::value_error("Loop: set_gait first");
        if (w.robot().n_legs() != n) throw nb::value_error("Loop: the world has another number of legs");
        loop::WorldPlant plant(w);
        if (policy) return eng.run(plant, *policy);
        return eng.run(plant, *gait);
    }
};

// A record's rows, or null for None (that column is not recorded: the engine skips it).
double* rows(nb::handle h, size_t n_max, size_t width, const char* name) {
    if (h.is_none()) return nullptr;
    WArr a = nb::cast<WArr>(h);
    if (a.size() != n_max * width)
        throw nb::value_error((std::string("Loop.set_records: ") + name + " has the wrong size").c_str());
    return a.data();
}

}  // namespace

// The gait law at a fixed heading for `ticks` ticks (loop::gait_ticks) on `plant`, from the state st and
// back into it: World.run_gait (a C++ plant: the GIL released) and run_gait_plant (a Python plant: held).
nb::dict run_gait_ticks(loop::Plant& plant, bool release_gil, gait::State<double>& st, const gait::Params<double>& p,
                        const CArr& dirs, int n, double heading, double tick_dt, long steps, long ticks,
                        nb::object att_err) {
    const double* err = nullptr;
    CArr e;
    if (!att_err.is_none()) {
        e = nb::cast<CArr>(att_err);
        check_len(e, 8 * static_cast<size_t>(ticks), "attitude_error (ticks x 8)");
        err = e.data();
    }
    if (ticks < 0 || steps < 1) throw nb::value_error("run_gait: ticks >= 0, steps_per_tick >= 1");
    const size_t T = static_cast<size_t>(ticks), nl = static_cast<size_t>(n);
    std::vector<double> t(T), pos(3 * T), quat(4 * T), legs(nl * T), cmd(nl * T), u(nl);
    loop::Records rec;
    rec.time = t.data(); rec.position = pos.data(); rec.orientation = quat.data();
    rec.leg_lengths = legs.data(); rec.commands = cmd.data();
    {
        std::optional<nb::gil_scoped_release> nogil;
        if (release_gil) nogil.emplace();
        loop::GaitDrive drive(p, dirs.data(), n);
        drive.state() = st;
        loop::gait_ticks(plant, drive, n, heading, tick_dt, steps, ticks, err, u.data(), rec);
        st = drive.state();
    }
    nb::dict d;
    d["time"] = make_array(std::move(t), {T});
    d["position"] = make_array(std::move(pos), {T, 3});
    d["orientation"] = make_array(std::move(quat), {T, 4});
    d["leg_lengths"] = make_array(std::move(legs), {T, nl});
    d["commands"] = make_array(std::move(cmd), {T, nl});
    return d;
}

void bind_engine(nb::module_& m) {
    nb::class_<Loop>(m, "Loop")
        .def(nb::init<int, double, long, double, long, double>(), nb::arg("n_legs"), nb::arg("tick"),
             nb::arg("steps"), nb::arg("tick_dt"), nb::arg("n_max"), nb::arg("heading"))
        .def("set_route",
             [](Loop& l, const CArr& pts, const CArr& dir, const CArr& s, const CArr& seg_len, double progress) {
                 const size_t np = s.size();
                 check_len(pts, 2 * np, "route points"); check_len(dir, 2 * (np - 1), "route dir");
                 check_len(seg_len, np - 1, "route seg_len");
                 l.eng.tracker.path.assign(pts.data(), dir.data(), s.data(), seg_len.data(), static_cast<int>(np));
                 l.eng.tracker.progress = progress;
             })
        .def("set_obstacles",
             [](Loop& l, const CArr& o) {
                 if (o.size() % 3) throw nb::value_error("obstacles: (M, 3) = x, y, radius");
                 l.eng.tracker.obstacles.clear();
                 for (size_t i = 0; i < o.size() / 3; ++i)
                     l.eng.tracker.obstacles.push_back({o.data()[3 * i], o.data()[3 * i + 1], o.data()[3 * i + 2]});
             })
        .def("set_tracker",
             [](Loop& l, double lookahead, double window, double goal_tolerance, double clearance) {
                 auto& t = l.eng.tracker;
                 t.lookahead = lookahead; t.window = window; t.goal_tolerance = goal_tolerance; t.clearance = clearance;
             })
        .def("set_camera",
             [](Loop& l, double rate, double latency, nb::object lost, nb::object noise) {
                 U8Arr lo = nb::cast<U8Arr>(lost);
                 CArr no = nb::cast<CArr>(noise);
                 check_len(no, 2 * lo.size(), "camera noise (K, 2)");
                 l.keep.push_back(lost);
                 l.keep.push_back(noise);
                 l.eng.camera = loop::CameraModel{rate, latency, lo.data(), no.data(), static_cast<long>(lo.size())};
                 l.eng.configure_camera_queue();
             })
        .def("set_controller",
             [](Loop& l, double deadband, double stall_distance, double stall_smoothing, double stall_time, bool watchdog,
                double kick_duration, double stuck_time, double stuck_progress) {
                 l.eng.ctl = loop::ControllerConfig{deadband, stall_distance, stall_smoothing, stall_time, watchdog,
                                                    kick_duration, stuck_time, stuck_progress};
             })
        .def("set_detour",
             [](Loop& l, double time, double progress, double offset, double ahead, double rejoin, double reach,
                double limit, double grow, double slope_sin, double slope_filter) {
                 l.eng.detour = loop::Detour{};
                 l.eng.detour.cfg = loop::DetourParams{time, progress, offset, ahead, rejoin, reach, limit, grow,
                                                       slope_sin, slope_filter};
             })
        .def("set_pile_move",
             [](Loop& l, const CArr& dirs, double time, double progress, double phase, double speed, const CArr& w) {
                 check_len(dirs, 3 * static_cast<size_t>(l.n), "dirs");
                 if (w.size() % 4 || w.size() == 0 || w.size() > 4 * loop::kPileMoveMaxPhases)
                     throw nb::value_error("pile_move moves: (phases, 4), 1 to 6 phases");
                 l.eng.pile_move = loop::PileMove{};
                 auto& c = l.eng.pile_move.cfg;
                 c.time = time; c.progress = progress; c.phase = phase; c.speed = speed;
                 c.phases = static_cast<int>(w.size() / 4);
                 for (int j = 0; j < c.phases; ++j)
                     for (int e = 0; e < 4; ++e) c.w[j][e] = w.data()[4 * j + e];
                 l.eng.pile_move.dirs.assign(dirs.data(), dirs.data() + dirs.size());
             })
        .def("set_events",
             [](Loop& l, const CArr& times, const std::vector<int>& kinds, const CArr& a, const CArr& b) {
                 const size_t e = times.size();
                 if (kinds.size() != e) throw nb::value_error("events: one kind per time");
                 check_len(a, 3 * e, "events a (E, 3)"); check_len(b, 3 * e, "events b (E, 3)");
                 l.eng.events.clear();
                 for (size_t i = 0; i < e; ++i) {
                     const double* x = a.data() + 3 * i;
                     const double* y = b.data() + 3 * i;
                     if (i && times.data()[i] < times.data()[i - 1]) throw nb::value_error("events: times must be sorted");
                     l.eng.events.push_back({times.data()[i], kinds[i], {x[0], x[1], x[2]}, {y[0], y[1], y[2]}});
                 }
             })
        .def("set_imu_faults",
             [](Loop& l, const CArr& start, const CArr& end, const std::vector<int>& kinds, double failsafe) {
                 const size_t k = start.size();
                 if (end.size() != k || kinds.size() != k) throw nb::value_error("imu faults: one start, end, kind each");
                 l.eng.imu_faults.clear();
                 for (size_t i = 0; i < k; ++i) l.eng.imu_faults.push_back({start.data()[i], end.data()[i], kinds[i]});
                 l.eng.imu_failsafe = failsafe;
             })
        .def("set_yaw_align",
             [](Loop& l, bool enabled, double window, double noise, double process, double ratio_min,
                double ratio_max, double height) {
                 l.eng.configure_yaw_align(loop::YawAlignParams{enabled, window, noise, process, ratio_min, ratio_max,
                                                                height});
             },
             nb::arg("enabled"), nb::arg("window"), nb::arg("noise"), nb::arg("process"), nb::arg("ratio_min"),
             nb::arg("ratio_max"), nb::arg("height"))
        .def("set_gait",
             [](Loop& l, const gait::Params<double>& p, const CArr& dirs) {
                 check_len(dirs, 3 * static_cast<size_t>(l.n), "dirs");
                 l.gait = std::make_unique<loop::GaitDrive>(p, dirs.data(), l.n);
             })
        .def("set_policy",  // after set_gait (which it needs): the policy drives from now on
             [](Loop& l, const policy::Params<double>& p, const CArr& dirs) {
                 check_len(dirs, 3 * static_cast<size_t>(l.n), "dirs");
                 if (l.n > policy::kMaxLegs) throw nb::value_error("Loop.set_policy: at most 64 legs");
                 l.policy = std::make_unique<loop::PolicyDrive>(p, dirs.data(), l.n);
             })
        .def("set_terrain", [](Loop& l, const Terrain& t) { l.terrain = t; l.has_terrain = true; l.eng.terrain = &l.terrain; })
        .def("set_records",
             [](Loop& l, size_t n_max, nb::handle time, nb::handle pos, nb::handle quat, nb::handle legs, nb::handle cmd,
                nb::handle heading, nb::handle imu, nb::handle cam, nb::handle yaw) {
                 const size_t n = static_cast<size_t>(l.n);
                 loop::Records& r = l.eng.rec;
                 r.time = rows(time, n_max, 1, "time");
                 r.position = rows(pos, n_max, 3, "position");
                 r.orientation = rows(quat, n_max, 4, "orientation");
                 r.leg_lengths = rows(legs, n_max, n, "leg_lengths");
                 r.commands = rows(cmd, n_max, n, "commands");
                 r.heading = rows(heading, n_max, 1, "heading");
                 r.imu = rows(imu, n_max, 4, "imu");
                 r.camera = rows(cam, n_max, 2, "camera");
                 r.yaw = rows(yaw, n_max, 1, "yaw");
                 for (nb::handle h : {time, pos, quat, legs, cmd, heading, imu, cam, yaw}) l.keep.push_back(nb::borrow(h));
             },
             nb::arg("n_max"), nb::arg("time").none(), nb::arg("position").none(), nb::arg("orientation").none(),
             nb::arg("leg_lengths").none(), nb::arg("commands").none(), nb::arg("heading").none(),
             nb::arg("imu").none(), nb::arg("camera").none(), nb::arg("yaw").none())
        .def("set_imu",
             [](Loop& l, nb::object err, long k0) {
                 CArr e = nb::cast<CArr>(err);
                 if (e.size() % 8) throw nb::value_error("imu errors: (K, 8)");
                 l.imu_keep = err;
                 l.eng.set_imu(e.data(), k0, static_cast<long>(e.size() / 8));
             })
        .def_prop_rw("pause_on_camera", [](const Loop& l) { return l.eng.pause_on_camera; },
                     [](Loop& l, bool v) { l.eng.pause_on_camera = v; })
        .def("run_world",
             [](Loop& l, World& w) {
                 nb::gil_scoped_release release;
                 return l.run_world(w);
             })
        .def("run_python",
             [](Loop& l, nb::object plant, nb::object drive) {  // GIL held: Python runs inside
                 std::unique_ptr<loop::Plant> p;
                 if (nb::isinstance<World>(plant)) p = std::make_unique<loop::WorldPlant>(nb::cast<World&>(plant));
                 else p = std::make_unique<PyPlant>(plant, l.n);
                 if (drive.is_none()) {
                     if (!l.gait) throw nb::value_error("Loop: set_gait first");
                     if (l.policy) return l.eng.run(*p, *l.policy);
                     return l.eng.run(*p, *l.gait);
                 }
                 PyDrive d(drive, l.n);
                 return l.eng.run(*p, d);
             },
             nb::arg("plant"), nb::arg("drive").none())
        .def("finish", [](Loop& l, int outcome) { l.eng.finish(outcome); })
        .def_prop_ro("tick", [](const Loop& l) { return l.eng.tick_index(); })
        .def_prop_ro("outcome", [](const Loop& l) { return l.eng.outcome(); })
        .def_prop_ro("heading", [](const Loop& l) { return l.eng.heading(); })
        .def_prop_ro("captures", [](const Loop& l) { return l.eng.captures(); })
        .def_prop_ro("events_fired", [](const Loop& l) { return l.eng.next_event(); })
        .def_prop_ro("detours", [](const Loop& l) { return l.eng.detour.count; })
        .def_prop_ro("detours_guarded", [](const Loop& l) { return l.eng.detour.guarded; })
        .def_prop_ro("pile_moves", [](const Loop& l) { return l.eng.pile_move.count; })
        .def_prop_ro("stuck_at", [](const Loop& l) { return l.eng.stuck_at(); })
        .def_prop_ro("yaw_estimate", [](const Loop& l) {  // [rad], or None before the first
            return l.eng.yaw_align.ready() ? nb::cast(l.eng.yaw_align.estimate()) : nb::none();
        })
        .def_prop_ro("yaw_windows", [](const Loop& l) { return l.eng.yaw_align.windows(); })
        .def_prop_ro("yaw_used", [](const Loop& l) { return l.eng.yaw_align.used(); })
        .def_prop_ro("progress", [](const Loop& l) { return l.eng.tracker.progress; })
        .def_prop_ro("gait_state", [](const Loop& l) {
            if (!l.gait) throw nb::value_error("Loop: no gait");
            return gait::State<double>(const_cast<loop::GaitDrive&>(*l.gait).state());
        });

    // The gait law at a fixed heading on a Python plant (MuJoCo) through the Plant interface: the same
    // run_gait_ticks as World.run_gait. GIL held (the plant is Python).
    m.def("run_gait_plant",
          [](nb::object adapter, gait::State<double>& st, const gait::Params<double>& p, const CArr& dirs,
             double heading, double tick_dt, long steps, long ticks, nb::object att_err) {
              const int nl = static_cast<int>(dirs.size() / 3);
              PyPlant plant(adapter, nl);
              return run_gait_ticks(plant, false, st, p, dirs, nl, heading, tick_dt, steps, ticks, att_err);
          },
          nb::arg("adapter"), nb::arg("state"), nb::arg("params"), nb::arg("dirs"), nb::arg("heading"),
          nb::arg("tick_dt"), nb::arg("steps"), nb::arg("ticks"), nb::arg("attitude_error").none());

    m.def("run_loops", [](std::vector<Loop*> loops, std::vector<World*> worlds, int threads) {
        if (loops.size() != worlds.size()) throw nb::value_error("run_loops: one world per loop");
        for (size_t i = 0; i < loops.size(); ++i)
            if (!loops[i] || !worlds[i]) throw nb::type_error("run_loops: None in the lists");
        const int count = static_cast<int>(loops.size());
        std::vector<int> stops(loops.size(), 0);
        std::vector<std::string> errors(loops.size());
        {
            nb::gil_scoped_release release;
            int want = threads <= 0 ? static_cast<int>(std::thread::hardware_concurrency()) : threads;
            want = std::max(1, std::min(want, count));
            ThreadPool pool(want);
            std::atomic<int> next{0};
            // each thread takes the next loop when it is free (trials differ in length)
            pool.run(want, [&](int) {
                for (int i = next.fetch_add(1); i < count; i = next.fetch_add(1)) {
                    try {
                        stops[i] = loops[i]->run_world(*worlds[i]);
                    } catch (const std::exception& e) {
                        stops[i] = -1;
                        errors[i] = e.what();
                    }
                }
            });
        }
        return nb::make_tuple(stops, errors);
    });
}
