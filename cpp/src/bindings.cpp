// nanobind module echinus._core: converts arrays and releases the GIL around stepping; no physics here.
// One binding file per header (bind_<header>.cpp) over the shared conversions of convert.hpp.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#include <nanobind/nanobind.h>

#include "echinus/world.hpp"

namespace nb = nanobind;

void bind_actuator(nb::module_& m);  // bind_actuator.cpp
void bind_route(nb::module_& m);     // bind_route.cpp
void bind_engine(nb::module_& m);    // bind_engine.cpp
void bind_policy(nb::module_& m);    // bind_policy.cpp
void bind_terrain(nb::module_& m);   // bind_terrain.cpp
void bind_gait(nb::module_& m);      // bind_gait.cpp
void bind_world(nb::module_& m);     // bind_world.cpp

NB_MODULE(_core, m) {
    m.doc() = "echinus compiled core (C++17): rigid body Eq. 1-5, soft-sphere contact Eq. 6-16";
    nb::exception<echinus::SimulationError>(m, "SimulationError", PyExc_RuntimeError);
    bind_actuator(m);
    bind_route(m);
    bind_engine(m);
    bind_policy(m);
    bind_terrain(m);
    bind_gait(m);
    bind_world(m);
}
