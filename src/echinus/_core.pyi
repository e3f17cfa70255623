# Type stub for the compiled module (cpp/src/bindings.cpp and one cpp/src/bind_<header>.cpp per header); the
# wrappers in echinus.sim.world, echinus.model.terrain and echinus.control give the typed API.
from typing import Any

Robot: Any
ContactParams: Any
Terrain: Any
World: Any
Batch: Any
GaitLaw: Any
GaitParams: Any
GaitState: Any
SimulationError: type[RuntimeError]

def terrain_query(terrain: Any, points: Any) -> tuple[Any, Any]: ...
def gait_step(state: Any, params: Any, dirs: Any, q: Any, psi: float, dt: float) -> Any: ...
# the closed loop (cpp/include/echinus/engine.hpp, cpp/src/bind_engine.cpp)
Loop: Any
def run_loops(loops: Any, worlds: Any, threads: int) -> Any: ...
def run_gait_plant(adapter: Any, state: Any, params: Any, dirs: Any, heading: float, tick_dt: float, steps: int,
                   ticks: int, attitude_error: Any) -> Any: ...
# the learned policy (cpp/include/echinus/policy.hpp, cpp/src/bind_policy.cpp)
PolicyParams: Any
def policy_rollout(params: Any, dirs: Any, q: Any, heading: Any, dt: float,
                   route: Any = None) -> tuple[Any, Any]: ...
# scoring (cpp/include/echinus/route.hpp, bind_route.cpp) and the actuator's kinematic helpers (actuator.hpp,
# bind_actuator.cpp)
def route_cross_track(points: Any, dirs: Any, s: Any, seg_len: Any, xy: Any) -> Any: ...
def route_progress(points: Any, dirs: Any, s: Any, seg_len: Any, xy: Any, window: float) -> Any: ...
def integrate_legs(start: Any, gains: Any, commands: Any, tick: float, lo: float, hi: float,
                   at: list[int]) -> Any: ...
def rate_limit(want: Any, start: Any, tick: float, vmax: float, lo: float, hi: float) -> tuple[Any, Any, int]: ...
