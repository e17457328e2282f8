#pragma once
// Marching-cubes case table, generated at start-up from a face rule instead of the
// classic hand-written 256-entry table: on each cube face the crossing edges are
// joined so that every inside corner is cut off on its own. Both cubes sharing a
// face make the same choice, so meshes are watertight (no cracks) and consistently
// oriented (counter-clockwise seen from the positive side).
//
// Corner c of a cube is at offset (c & 1, (c >> 1) & 1, (c >> 2) & 1).
// Edge e joins corners kEdgeCorners[e][0] -> [1], along axis kEdgeAxis[e].
#include <array>
#include <cstdint>
#include <vector>

namespace vitrine::cloud::mc {

extern const std::array<std::array<int, 2>, 12> kEdgeCorners;
extern const std::array<int, 12> kEdgeAxis;

// Triangles (triples of edge indices) for a cube whose corners with value < 0 are
// the set bits of `case_index` (bit c = corner c inside).
const std::vector<std::array<std::uint8_t, 3>>& CaseTriangles(int case_index);

}  // namespace vitrine::cloud::mc

namespace vitrine::cloud::mc {
// Reference extraction on a dense grid (values[x + nx * (y + ny * z)], NaN = unobserved),
// vertices at grid units; used by tests to check the table on arbitrary fields.
// Returns triangles over vertex ids; vertex positions in `vertices`.
void MarchDenseGrid(const std::vector<float>& values, int nx, int ny, int nz, std::vector<std::array<float, 3>>* vertices,
                    std::vector<std::array<std::uint32_t, 3>>* triangles);
}  // namespace vitrine::cloud::mc
