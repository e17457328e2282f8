// KITTI trajectories (core/trajectory_io).
#include "fuzz_util.h"
#include "vitrine/core/trajectory_io.h"

VITRINE_FUZZ_TARGET([](const std::string& text) { vitrine::ParseKittiTrajectory(text, "fuzz.txt"); })
