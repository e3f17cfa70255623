// The paper robot's 12 leg directions (RobotSpec.paper12().leg_directions, Table 1's dodecahedron face
// normals) in float, for the AVR size and cycle harnesses of this folder.
// Paper: Yang et al., "Contact Mechanics-based Gait Generation and Trajectory Tracking Algorithm for
// Radial-skeleton Robots" (Beihang University, 2022); its Eq., Fig., Table and Sec. numbers are cited here.
#pragma once

const float kDirs[12 * 3] = {
    0.303531f,  -0.525731f, -0.794654f, -0.491123f, -0.850651f, -0.187592f,
    -0.607062f, 0.0f,       -0.794654f, -0.303531f, -0.525731f, 0.794654f,
    -0.491123f, 0.850651f,  -0.187592f, 0.982247f,  0.0f,       -0.187592f,
    0.303531f,  0.525731f,  -0.794654f, 0.491123f,  -0.850651f, 0.187592f,
    -0.982247f, 0.0f,       0.187592f,  -0.303531f, 0.525731f,  0.794654f,
    0.491123f,  0.850651f,  0.187592f,  0.607062f,  0.0f,       0.794654f};
