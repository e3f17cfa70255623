// Prints a trace of the core stepping a 12-legged robot (dodecahedron face normals, random legs) on
// flat ground, boxes, two planes, a heightfield and (a heavy robot) flat ground, in hexadecimal floats.
// CMake builds it three times, with World::step's AVX2/baseline clones, with -DECHINUS_NO_CLONES, and
// with -DECHINUS_FULL_PASS1 (pass 1 always reads the loads), and two tests require the same bytes: the
// clones round every operation alike (on a CPU without AVX2 both run the baseline), and pass 1's
// load-free shortcut changes no bit.
#include <cmath>
#include <cstdio>
#include <vector>

#include "echinus/world.hpp"

using namespace echinus;

static Robot dodecahedron() {
    Robot r;
    const double phi = (1.0 + std::sqrt(5.0)) / 2.0;
    const double v[12][3] = {{0, 1, phi}, {0, -1, phi}, {0, 1, -phi}, {0, -1, -phi}, {1, phi, 0}, {-1, phi, 0},
                             {1, -phi, 0}, {-1, -phi, 0}, {phi, 0, 1}, {-phi, 0, 1}, {phi, 0, -1}, {-phi, 0, -1}};
    for (const auto& d : v) {
        const double s = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        r.dirs.push_back({d[0] / s, d[1] / s, d[2] / s});
    }
    return r;
}

int main() {
    const Robot r = dodecahedron();
    std::vector<Terrain> ts(4);
    ts[0].add_plane({0, 0, 1}, 0.0);
    ts[1].add_plane({0, 0, 1}, 0.0);
    const double c = std::cos(0.4), s = std::sin(0.4);
    Mat3 R{};
    R.m[0][0] = c; R.m[0][1] = -s; R.m[1][0] = s; R.m[1][1] = c; R.m[2][2] = 1;
    ts[1].add_box({0.05, 0.0, 0.02}, {0.3, 0.2, 0.02}, R);
    ts[1].add_box({0.10, 0.05, 0.02}, {0.2, 0.2, 0.02}, R);  // overlapping, coplanar top
    ts[2].add_plane({0, 0, 1}, 0.0);
    ts[2].add_plane({-std::sin(0.2), 0, std::cos(0.2)}, -0.05);
    std::vector<double> h(16 * 16);
    for (int i = 0; i < 16; ++i)
        for (int j = 0; j < 16; ++j) h[i * 16 + j] = 0.03 * std::sin(0.7 * i) * std::cos(0.5 * j);
    ts[3].add_heightfield(h, 16, 16, 0.1, -0.8, -0.8);
    unsigned seed = 7;
    auto rnd = [&] { seed = seed * 1103515245u + 12345u; return ((seed >> 8) & 0xffff) / 65535.0; };
    std::vector<double> u(r.n_legs());
    // 4: flat ground again with a robot 12 times as heavy (stance legs stalled and back-driven)
    Robot heavy = r;
    heavy.mass *= 12.0;
    heavy.backdrive_force = 1.5 * heavy.force_limit;
    ts.push_back(ts[0]);
    for (size_t k = 0; k < ts.size(); ++k) {
        World w(k == 4 ? heavy : r, ts[k], ContactParams{}, 5e-4);
        Quat q{rnd() - 0.5, rnd() - 0.5, rnd() - 0.5, rnd() - 0.5};
        w.reset({0.0, 0.0, 0.35}, normalized(q), nullptr, {}, {});
        for (int b = 0; b < 150; ++b) {
            for (double& x : u) x = (rnd() < 0.5 ? -1.0 : 1.0) * r.leg_speed;
            w.step(u.data(), 40);
            const State& st = w.state();
            std::printf("%zu %d %a %a %a %a %a %a %a", k, b, st.position.x, st.position.y, st.position.z,
                        st.orientation.w, st.orientation.x, st.orientation.y, st.orientation.z);
            for (double L : w.leg_lengths()) std::printf(" %a", L);
            for (const Vec3& f : w.contact_forces()) std::printf(" %a %a %a", f.x, f.y, f.z);
            for (double ld : w.leg_loads()) std::printf(" %a", ld);
            std::printf("\n");
        }
    }
    return 0;
}
