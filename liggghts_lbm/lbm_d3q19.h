// D3Q19 velocity set: directions, weights, opposites (Qian, d'Humieres &
// Lallemand 1992). Pure constants; no state.
#pragma once

namespace lbm {

constexpr int kQ = 19;  // number of discrete velocities

// Direction 0 is rest; opposite pairs are (1,2), (3,4), ..., (17,18), so
// opposite(i) = i + 1 for odd i and i - 1 for even i > 0.
inline constexpr int kCx[kQ] = {0, 1, -1, 0, 0, 0, 0, 1, -1, 1, -1, 1, -1, 0, 0, 1, -1, 0, 0};
inline constexpr int kCy[kQ] = {0, 0, 0, 1, -1, 0, 0, 1, -1, 0, 0, 0, 0, 1, -1, -1, 1, 1, -1};
inline constexpr int kCz[kQ] = {0, 0, 0, 0, 0, 1, -1, 0, 0, 1, -1, -1, 1, 1, -1, 0, 0, -1, 1};
inline constexpr int kOpposite[kQ] = {0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9, 12, 11, 14, 13, 16, 15, 18, 17};
// Lattice weights: 1/3 rest, 1/18 axis, 1/36 diagonal. The rest weight is
// 1 - (6/18 + 12/36) evaluated in binary, so that the 19 weights sum to
// exactly 1: with fl(1/3) the equilibrium would lose 5.6e-17 rho of mass per
// node and step (a drift of ~1e-12 per 1e4 steps).
inline constexpr double kWeight[kQ] = {1.0 - (6.0 * (1.0 / 18) + 12.0 * (1.0 / 36)), 1.0 / 18, 1.0 / 18, 1.0 / 18, 1.0 / 18,
                                       1.0 / 18, 1.0 / 18, 1.0 / 36, 1.0 / 36, 1.0 / 36,
                                       1.0 / 36, 1.0 / 36, 1.0 / 36, 1.0 / 36, 1.0 / 36,
                                       1.0 / 36, 1.0 / 36, 1.0 / 36, 1.0 / 36};
constexpr double kCs2 = 1.0 / 3.0;  // lattice speed of sound squared

}  // namespace lbm
