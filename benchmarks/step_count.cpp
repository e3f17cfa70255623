// Instructions per step of the core, for valgrind --tool=callgrind (see benchmarks/terrain_scaling.py):
//   step_count SCENE STEPS [broad=1] [held=0]   reads legs/planes/boxes from SCENE (written by
// benchmarks/step_scene.py) and steps the world with a fixed pseudo-random +-leg_speed pattern changing
// every 40 steps; held=1 commands every leg to 0 instead (the robot at rest on its feet).
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "echinus/world.hpp"

using namespace echinus;

int main(int argc, char** argv) {
    if (argc < 3) { std::fprintf(stderr, "usage: step_count SCENE STEPS [broad=1] [held=0]\n"); return 2; }
    FILE* f = std::fopen(argv[1], "r");
    if (!f) { std::perror(argv[1]); return 2; }
    Robot r;
    Terrain t;
    char kind[16];
    double px = 0, py = 0, pz = 0.2;
    while (std::fscanf(f, "%15s", kind) == 1) {
        if (!std::strcmp(kind, "leg")) {
            Vec3 d; if (std::fscanf(f, "%lf %lf %lf", &d.x, &d.y, &d.z) != 3) return 3; r.dirs.push_back(d);
        } else if (!std::strcmp(kind, "plane")) {
            Vec3 n; double o; if (std::fscanf(f, "%lf %lf %lf %lf", &n.x, &n.y, &n.z, &o) != 4) return 3; t.add_plane(n, o);
        } else if (!std::strcmp(kind, "box")) {
            Vec3 c, h; Mat3 R;
            if (std::fscanf(f, "%lf %lf %lf %lf %lf %lf", &c.x, &c.y, &c.z, &h.x, &h.y, &h.z) != 6) return 3;
            for (auto& row : R.m) for (double& x : row) if (std::fscanf(f, "%lf", &x) != 1) return 3;
            t.add_box(c, h, R);
        } else if (!std::strcmp(kind, "start")) {
            if (std::fscanf(f, "%lf %lf %lf", &px, &py, &pz) != 3) return 3;
        }
    }
    std::fclose(f);
    const long steps = std::atol(argv[2]);
    const bool broad = argc < 4 || std::atoi(argv[3]) != 0;
    const bool held = argc >= 5 && std::atoi(argv[4]) != 0;
    World w(r, t, ContactParams{}, 5e-4, {0, 0, -9.81}, broad);
    w.reset({px, py, pz}, {1, 0, 0, 0}, nullptr, {}, {});
    std::vector<double> u(r.n_legs());
    unsigned s = 12345;
    for (long k = 0; k < steps; k += 40) {
        for (double& x : u) { s = s * 1103515245u + 12345u; x = held ? 0.0 : ((s >> 16) & 1) ? r.leg_speed : -r.leg_speed; }
        w.step(u.data(), steps - k < 40 ? steps - k : 40);
    }
    std::printf("%.17g %.17g %.17g\n", w.state().position.x, w.state().position.y, w.state().position.z);
    return 0;
}
