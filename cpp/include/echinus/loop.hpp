// Python twin: echinus.control.loop (run_closed_loop: this compiled loop, or the Python reference).
// echinus/loop.hpp -- the compiled closed loop of Fig. 7 in one include: plant.hpp (the plant
// interface), tracker.hpp (Fig. 6), yaw_align.hpp, engine.hpp (the drives, the tick loop, gait_ticks).
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

#include "echinus/engine.hpp"
#include "echinus/plant.hpp"
#include "echinus/tracker.hpp"
#include "echinus/yaw_align.hpp"
