// Robots the C++ tests share.
#pragma once

#include <cmath>

#include "echinus/robot.hpp"

namespace echinus_test {

// A tripod: three legs 37.38 deg from straight down (the paper's stance), one leg up.
inline echinus::Robot tripod() {
    echinus::Robot r;
    const double th = 37.38 * M_PI / 180.0;
    for (int i = 0; i < 3; ++i) {
        const double a = 2.0 * M_PI * i / 3.0;
        r.dirs.push_back({std::sin(th) * std::cos(a), std::sin(th) * std::sin(a), -std::cos(th)});
    }
    r.dirs.push_back({0, 0, 1});
    return r;
}

}  // namespace echinus_test
