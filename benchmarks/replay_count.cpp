// Replays the terrain benchmark's trials (scene files of benchmarks/trial_scene.py) through World::step,
// one call per control tick, for valgrind --tool=callgrind and for process-CPU timing of the core alone
// on the benchmark's own trajectories:
//   replay_count SCENE [reps=1] [broad=1]
// Prints each trial's final position (hexadecimal) and whether it is the closed loop's bit for bit,
// then the steps, the CPU time of the stepping and the steps per second.
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <vector>

#include "echinus/world.hpp"

using namespace echinus;

namespace {
FILE* in = nullptr;
void want(const char* key) {
    char b[32];
    if (std::fscanf(in, "%31s", b) != 1 || std::strcmp(b, key) != 0) {
        std::fprintf(stderr, "scene: expected '%s'\n", key);
        std::exit(3);
    }
}
double num() {
    double x;
    if (std::fscanf(in, "%lf", &x) != 1) { std::fprintf(stderr, "scene: expected a number\n"); std::exit(3); }
    return x;
}
long whole() { return static_cast<long>(num()); }
Vec3 vec() {
    const double a = num(), b = num(), c = num();
    return {a, b, c};
}
}  // namespace

int main(int argc, char** argv) {
    if (argc < 2) { std::fprintf(stderr, "usage: replay_count SCENE [reps=1] [broad=1]\n"); return 2; }
    in = std::fopen(argv[1], "r");
    if (!in) { std::perror(argv[1]); return 2; }
    const int reps = argc > 2 ? std::atoi(argv[2]) : 1;
    const bool broad = argc <= 3 || std::atoi(argv[3]) != 0;
    want("nscenes");
    const long scenes = whole();
    long steps = 0, same = 0;
    double cpu = 0.0;
    for (long sc = 0; sc < scenes; ++sc) {
        Robot r;
        want("robot");
        const long nl = whole();
        r.leg_min = num(); r.leg_max = num(); r.foot_radius = num(); r.leg_speed = num(); r.force_limit = num();
        r.backdrive_force = num(); r.backdrive_damping = num(); r.mass = num(); r.inertia = vec();
        for (long i = 0; i < nl; ++i) { want("leg"); r.dirs.push_back(vec()); }
        ContactParams cp;
        want("contact");
        cp.k_n = num(); cp.c_n = num(); cp.k_s = num(); cp.c_s = num(); cp.mu_s = num();
        want("dt");
        const double dt = num();
        const Vec3 g = vec();
        Terrain t;
        want("prims");
        const long np = whole();
        for (long k = 0; k < np; ++k) {
            char kind[16];
            if (std::fscanf(in, "%15s", kind) != 1) return 3;
            if (!std::strcmp(kind, "plane")) {
                const Vec3 n = vec();
                t.add_plane(n, num());
            } else if (!std::strcmp(kind, "box")) {
                const Vec3 c = vec(), h = vec();
                Mat3 R;
                for (auto& row : R.m)
                    for (double& x : row) x = num();
                t.add_box(c, h, R);
            } else {
                const long nx = whole(), ny = whole();
                const double cell = num(), ox = num(), oy = num();
                std::vector<double> h(static_cast<size_t>(nx * ny));
                for (double& x : h) x = num();
                t.add_heightfield(h, static_cast<int>(nx), static_cast<int>(ny), cell, ox, oy);
            }
        }
        World w(r, t, cp, dt, g, broad);
        std::vector<double> a(nl), b(nl);
        want("gains");
        for (double& x : a) x = num();
        w.set_leg_gains(a.data());
        want("faults");
        for (double& x : a) x = num();
        for (double& x : b) x = num();
        for (long i = 0; i < nl; ++i) w.set_leg_fault(static_cast<int>(i), a[i], b[i]);
        want("init");
        const Vec3 p = vec();
        Quat q;
        q.w = num(); q.x = num(); q.y = num(); q.z = num();
        const Vec3 v = vec(), om = vec();
        std::vector<double> L(nl);
        for (double& x : L) x = num();
        want("commands");
        const long T = whole(), sub = whole();
        std::vector<double> cmd(static_cast<size_t>(T * nl));
        for (double& x : cmd) x = num();
        want("expect");
        const Vec3 e = vec();
        for (int rep = 0; rep < reps; ++rep) {
            w.reset(p, q, L.data(), v, om);
            const std::clock_t c0 = std::clock();
            for (long k = 0; k < T; ++k) w.step(cmd.data() + k * nl, sub);
            cpu += static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
            steps += T * sub;
            if (rep == 0) {
                const Vec3 z = w.state().position;
                const bool ok = z.x == e.x && z.y == e.y && z.z == e.z;
                same += ok;
                std::printf("trial %ld: %a %a %a %s\n", sc, z.x, z.y, z.z, ok ? "same" : "DIFFERENT");
            }
        }
    }
    std::printf("%ld/%ld trials end where the closed loop did; %ld steps, %.3f s CPU, %.3f M steps/s\n", same, scenes,
                steps, cpu, steps / cpu / 1e6);
    return same == scenes ? 0 : 1;
}
