// Fused in-place stream-collide kernel for D3Q19: TRT (default) or BGK collision,
// optional Smagorinsky LES, Guo body forcing. Lattice units throughout.
#pragma once

#include "lbm_lattice.h"

namespace lbm {

enum class CollisionModel { kTRT, kBGK };

struct CollisionParams {
  CollisionModel model = CollisionModel::kTRT;
  double tau = 0.6;                // molecular relaxation time (nu = cs^2 (tau - 1/2))
  double magic = 3.0 / 16.0;       // TRT magic parameter Lambda (Ginzburg 2008); 3/16 puts
                                   // half-way bounce-back walls exactly mid-link for Poiseuille
  double smagorinsky_cs = 0.0;     // Smagorinsky constant; 0 disables LES (and its cost)
  double force[3] = {0.0, 0.0, 0.0};  // body force density (lattice units), Guo et al. (2002)
  // Bulk relaxation time: 0 = off (TRT/BGK relax the trace of the momentum
  // flux with the shear rate: bulk viscosity (2/3) nu); > 1/2: the trace of
  // the non-equilibrium momentum flux relaxes with 1/bulk_tau, kinematic bulk
  // viscosity (2/9)(bulk_tau - 1/2) (Dellar 2001, Phys. Rev. E 64, 031203),
  // which damps sound waves without changing incompressible flow.
  double bulk_tau = 0.0;
  // Taken off the rest population of every node the sweep collides, as it
  // reads it (T(double(f_0) - rest_removal), T the storage type): a uniform
  // mass removal that costs no sweep of its own (the particle coupling's
  // mass_conserving global, coupling_core.h). 0 changes nothing (bitwise).
  double rest_removal = 0.0;
};

// Kinematic bulk viscosity zeta/rho (lattice units) <-> bulk relaxation time
// of the trace correction (Dellar 2001, eq. for D3Q19, cs^2 = 1/3).
inline double bulk_tau_from_viscosity(double nu_bulk) { return 0.5 + 4.5 * nu_bulk; }
inline double bulk_viscosity_from_tau(double bulk_tau) { return (bulk_tau - 0.5) / 4.5; }

// Step diagnostics gathered on the fly by the kernel (owned fluid nodes only).
struct StepDiagnostics {
  double mass = 0.0;               // sum of rho
  double momentum[3] = {0, 0, 0};  // sum of rho u
  double max_speed = 0.0;          // max |u|
  long long nonfinite_cell = -1;   // first cell index with NaN/Inf rho or u, -1 if none
};

// One fused stream-collide sweep over the owned fluid nodes of `lattice`, in
// place (AA pattern, lbm_lattice.h): reads every node's pull slots (ghost and
// boundary slots already filled), writes its post slots, then flips the
// lattice's phase. Storage precision as the lattice's, arithmetic double.
// If diag is non-null, fills it.
void stream_collide(Lattice &lattice, const CollisionParams &params, StepDiagnostics *diag);

// TRT antisymmetric rate from the magic parameter:
//   Lambda = (1/omega+ - 1/2)(1/omega- - 1/2), omega+ = 1/tau
//   => omega- = 1 / (1/2 + Lambda / (tau - 1/2)).
double trt_omega_minus(double tau, double magic);

// Smagorinsky closed form (Hou et al. 1996; Yu, Girimaji & Luo 2005), lattice
// units: total relaxation time tau0 + tau_t with
//   tau_t = (sqrt(tau0^2 + 18 Cs^2 sqrt(2 Q) / rho) - tau0) / 2,
//   Q = Pi^neq : Pi^neq,  Pi^neq = sum_i c_i c_i (f_i - f_i^eq)  (pre-collision).
double les_total_tau(double tau0, double smagorinsky_cs, double q, double rho);

// Test hook: the same sweep as stream_collide() but always through the LES
// kernel instantiation, even when params.smagorinsky_cs == 0 (then it must
// reproduce stream_collide() bit for bit; see test_lbm_flow.cpp).
void stream_collide_les_kernel(Lattice &lattice, const CollisionParams &params, StepDiagnostics *diag);

}  // namespace lbm
