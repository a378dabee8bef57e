#include "lbm_halo.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "lbm_prefetch.h"

namespace lbm {

namespace {

template <typename T>
MPI_Datatype mpi_type();
template <>
MPI_Datatype mpi_type<double>() {
  return MPI_DOUBLE;
}
template <>
MPI_Datatype mpi_type<float>() {
  return MPI_FLOAT;
}
template <>
MPI_Datatype mpi_type<std::uint8_t>() {
  return MPI_UINT8_T;
}

// Inclusive ranges of the layer `layer` along d for the pass along d: ghost
// cells included in the dimensions already exchanged (< d), owned range in
// the others.
void layer_range(const int n[3], int d, int layer, int lo[3], int hi[3]) {
  for (int e = 0; e < 3; ++e) {
    if (e == d) {
      lo[e] = hi[e] = layer;
    } else if (e < d) {
      lo[e] = -1;
      hi[e] = n[e];
    } else {
      lo[e] = 0;
      hi[e] = n[e] - 1;
    }
  }
}

std::size_t layer_cells(const int n[3], int d) {
  int lo[3], hi[3];
  layer_range(n, d, 0, lo, hi);
  std::size_t count = 1;
  for (int e = 0; e < 3; ++e) count *= static_cast<std::size_t>(hi[e] - lo[e] + 1);
  return count;
}

// Cells of the whole padded layer along d (the phase-0 reverse pass).
std::size_t padded_layer_cells(const int n[3], int d) {
  std::size_t count = 1;
  for (int e = 0; e < 3; ++e)
    if (e != d) count *= static_cast<std::size_t>(n[e] + 2);
  return count;
}

void padded_layer_range(const int n[3], int d, int layer, int lo[3], int hi[3]) {
  for (int e = 0; e < 3; ++e) {
    lo[e] = e == d ? layer : -1;
    hi[e] = e == d ? layer : n[e];
  }
}

struct Indexer {
  std::size_t sy, sz;
  std::size_t operator()(int x, int y, int z) const {
    return static_cast<std::size_t>(z + 1) * sz + static_cast<std::size_t>(y + 1) * sy + static_cast<std::size_t>(x + 1);
  }
};

// A face normal to x is one cell per row, a row (one cache line) apart:
// its cells are fetched kRowsAhead rows ahead.
constexpr int kRowsAhead = 8;

template <typename T>
std::size_t pack(const T *data, std::size_t stride, const int *comps, int nc, const int lo[3], const int hi[3],
                 const Indexer &ix, T *buf) {
  std::size_t p = 0;
  const int w = hi[0] - lo[0] + 1;
  for (int k = 0; k < nc; ++k) {
    const T *base = data + static_cast<std::size_t>(comps[k]) * stride;
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y) {
        const T *row = base + ix(lo[0], y, z);
        if (w == 1 && y + kRowsAhead <= hi[1]) prefetch_read(base + ix(lo[0], y + kRowsAhead, z));
        for (int x = 0; x < w; ++x) buf[p++] = row[x];
      }
  }
  return p;
}

template <typename T>
void unpack(T *data, std::size_t stride, const int *comps, int nc, const int lo[3], const int hi[3],
            const Indexer &ix, const T *buf, bool fluid_to_ghost) {
  std::size_t p = 0;
  const int w = hi[0] - lo[0] + 1;
  for (int k = 0; k < nc; ++k) {
    T *base = data + static_cast<std::size_t>(comps[k]) * stride;
    for (int z = lo[2]; z <= hi[2]; ++z)
      for (int y = lo[1]; y <= hi[1]; ++y) {
        T *row = base + ix(lo[0], y, z);
        if (w == 1 && y + kRowsAhead <= hi[1]) prefetch_write(base + ix(lo[0], y + kRowsAhead, z));
        if (fluid_to_ghost) {
          for (int x = 0; x < w; ++x) {
            const T v = buf[p++];
            row[x] = v == static_cast<T>(kFluid) ? static_cast<T>(kGhost) : v;
          }
        } else {
          for (int x = 0; x < w; ++x) row[x] = buf[p++];
        }
      }
  }
}

template <typename T>
void local_copy(T *data, std::size_t stride, const int *comps, int nc, const int slo[3], const int shi[3],
                const int dlo[3], const Indexer &ix, bool fluid_to_ghost) {
  const int w = shi[0] - slo[0] + 1;
  for (int k = 0; k < nc; ++k) {
    T *base = data + static_cast<std::size_t>(comps[k]) * stride;
    for (int z = slo[2], zd = dlo[2]; z <= shi[2]; ++z, ++zd)
      for (int y = slo[1], yd = dlo[1]; y <= shi[1]; ++y, ++yd) {
        const T *s = base + ix(slo[0], y, z);
        T *t = base + ix(dlo[0], yd, zd);
        if (fluid_to_ghost) {
          for (int x = 0; x < w; ++x) t[x] = s[x] == static_cast<T>(kFluid) ? static_cast<T>(kGhost) : s[x];
        } else {
          for (int x = 0; x < w; ++x) t[x] = s[x];
        }
      }
  }
}

// Periodic self-copy along x (one rank along x): both ghost columns of a row
// in one sweep. x = -1 and x = 0 (and x = nx-1, x = nx) share cache lines, so
// this touches two lines per row instead of four in two separate sweeps.
template <typename T>
void self_copy_x(T *data, std::size_t stride, const int *clo, int nlo, const int *chi, int nhi, const int n[3],
                 const Indexer &ix, bool fluid_to_ghost) {
  bool to_lo[kQ] = {}, to_hi[kQ] = {};
  int kmax = 0;
  for (int k = 0; k < nlo; ++k) to_lo[clo[k]] = true, kmax = std::max(kmax, clo[k] + 1);
  for (int k = 0; k < nhi; ++k) to_hi[chi[k]] = true, kmax = std::max(kmax, chi[k] + 1);
  const int nx = n[0];
  auto conv = [fluid_to_ghost](T v) {
    return fluid_to_ghost && v == static_cast<T>(kFluid) ? static_cast<T>(kGhost) : v;
  };
  for (int k = 0; k < kmax; ++k) {
    if (!to_lo[k] && !to_hi[k]) continue;
    T *base = data + static_cast<std::size_t>(k) * stride;
    const bool lo = to_lo[k], hi = to_hi[k];
    for (int z = 0; z < n[2]; ++z)
      for (int y = 0; y < n[1]; ++y) {
        T *row = base + ix(0, y, z);  // row[-1] .. row[nx]
        const T first = row[0], last = row[nx - 1];
        if (lo) row[-1] = conv(last);
        if (hi) row[nx] = conv(first);
      }
  }
}

}  // namespace

HaloExchange::HaloExchange(const BlockDecomposition &decomp, HaloMode mode) : decomp_(decomp), mode_(mode) {
  if (decomp_.comm == MPI_COMM_NULL) throw std::invalid_argument("HaloExchange: decomposition has no communicator");
  MPI_Comm_dup(decomp_.comm, &comm_);
  for (int d = 0; d < 3; ++d) n_[d] = decomp_.local_nodes[d];
  for (int i = 0; i < kQ; ++i) all_[i] = i;
  const int *c[3] = {kCx, kCy, kCz};
  for (int d = 0; d < 3; ++d) {
    int nl = 0, nh = 0;
    for (int i = 0; i < kQ; ++i) {
      if (c[d][i] == -1) out_lo_[d][nl++] = i;
      if (c[d][i] == 1) out_hi_[d][nh++] = i;
    }
    if (nl != 5 || nh != 5) throw std::logic_error("HaloExchange: D3Q19 velocity set inconsistent");
  }
  for (int d = 0; d < 3; ++d) {
    const std::size_t cells = padded_layer_cells(n_, d);  // the reverse pass spans the padded layer
    for (int side = 0; side < 2; ++side) {
      const int nb = decomp_.neighbour_rank[d][side];
      if (nb == MPI_PROC_NULL || nb == decomp_.rank) continue;  // nothing, or a local copy
      send_[d][side].assign(cells * kQ * sizeof(double), 0);
      recv_[d][side].assign(cells * kQ * sizeof(double), 0);
    }
  }
}

HaloExchange::~HaloExchange() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized && comm_ != MPI_COMM_NULL) MPI_Comm_free(&comm_);
}

void HaloExchange::check(const Lattice &lattice) const {
  if (lattice.nx() != n_[0] || lattice.ny() != n_[1] || lattice.nz() != n_[2])
    throw std::invalid_argument("HaloExchange: lattice block " + std::to_string(lattice.nx()) + "x" +
                                std::to_string(lattice.ny()) + "x" + std::to_string(lattice.nz()) +
                                " does not match the decomposition's " + std::to_string(n_[0]) + "x" +
                                std::to_string(n_[1]) + "x" + std::to_string(n_[2]));
}

template <typename T>
void HaloExchange::run(T *data, std::size_t stride, int ncomp, bool inward, bool fluid_to_ghost) {
  // inward: per-dimension lists of the 5 slots the phase-1 sweep reads across
  // each face (A[k] with c_k pointing out of the block through that face, see
  // lbm_lattice.h); otherwise components 0..ncomp-1 of every ghost cell.
  const Indexer ix{static_cast<std::size_t>(n_[0] + 2),
                   static_cast<std::size_t>(n_[0] + 2) * static_cast<std::size_t>(n_[1] + 2)};
  const MPI_Datatype type = mpi_type<T>();
  const int ncomp_lo = inward ? 5 : ncomp;
  const int ncomp_hi = inward ? 5 : ncomp;
  for (int d = 0; d < 3; ++d) {
    const int *clo = inward ? out_lo_[d] : all_;  // into the lower ghost (c_d = -1 if inward)
    const int *chi = inward ? out_hi_[d] : all_;  // into the upper ghost (c_d = +1 if inward)
    const int lower = decomp_.neighbour_rank[d][0];
    const int upper = decomp_.neighbour_rank[d][1];
    int own_lo[3], own_lo_hi[3], own_hi[3], own_hi_hi[3];  // layers 0 and n-1
    int gh_lo[3], gh_lo_hi[3], gh_hi[3], gh_hi_hi[3];      // layers -1 and n
    layer_range(n_, d, 0, own_lo, own_lo_hi);
    layer_range(n_, d, n_[d] - 1, own_hi, own_hi_hi);
    layer_range(n_, d, -1, gh_lo, gh_lo_hi);
    layer_range(n_, d, n_[d], gh_hi, gh_hi_hi);

    if (lower == decomp_.rank || upper == decomp_.rank) {
      // Periodic with one rank along d (both neighbours are this rank).
      if (d == 0) {
        self_copy_x(data, stride, clo, ncomp_lo, chi, ncomp_hi, n_, ix, fluid_to_ghost);
        continue;
      }
      local_copy(data, stride, clo, ncomp_lo, own_hi, own_hi_hi, gh_lo, ix, fluid_to_ghost);
      local_copy(data, stride, chi, ncomp_hi, own_lo, own_lo_hi, gh_hi, ix, fluid_to_ghost);
      continue;
    }
    if (lower == MPI_PROC_NULL && upper == MPI_PROC_NULL) continue;

    MPI_Request req[4];
    int nreq = 0;
    const int tag_up = 2 * d + 1;  // travels to the upper neighbour, lands in its lower ghost
    const int tag_down = 2 * d;    // travels to the lower neighbour, lands in its upper ghost
    const std::size_t cells = layer_cells(n_, d);
    T *rbuf_lo = reinterpret_cast<T *>(recv_[d][0].data());
    T *rbuf_hi = reinterpret_cast<T *>(recv_[d][1].data());
    T *sbuf_lo = reinterpret_cast<T *>(send_[d][0].data());
    T *sbuf_hi = reinterpret_cast<T *>(send_[d][1].data());
    if (lower != MPI_PROC_NULL)
      MPI_Irecv(rbuf_lo, static_cast<int>(cells * ncomp_lo), type, lower, tag_up, comm_, &req[nreq++]);
    if (upper != MPI_PROC_NULL)
      MPI_Irecv(rbuf_hi, static_cast<int>(cells * ncomp_hi), type, upper, tag_down, comm_, &req[nreq++]);
    if (lower != MPI_PROC_NULL) {
      const std::size_t count = pack(data, stride, chi, ncomp_hi, own_lo, own_lo_hi, ix, sbuf_lo);
      MPI_Isend(sbuf_lo, static_cast<int>(count), type, lower, tag_down, comm_, &req[nreq++]);
    }
    if (upper != MPI_PROC_NULL) {
      const std::size_t count = pack(data, stride, clo, ncomp_lo, own_hi, own_hi_hi, ix, sbuf_hi);
      MPI_Isend(sbuf_hi, static_cast<int>(count), type, upper, tag_up, comm_, &req[nreq++]);
    }
    MPI_Waitall(nreq, req, MPI_STATUSES_IGNORE);
    if (lower != MPI_PROC_NULL) unpack(data, stride, clo, ncomp_lo, gh_lo, gh_lo_hi, ix, rbuf_lo, fluid_to_ghost);
    if (upper != MPI_PROC_NULL) unpack(data, stride, chi, ncomp_hi, gh_hi, gh_hi_hi, ix, rbuf_hi, fluid_to_ghost);
  }
}

void HaloExchange::exchange(Lattice &lattice) {
  check(lattice);
  if (lattice.phase() == 1) {
    lattice.with_data([&](auto *A) { run(A, lattice.cell_count(), kQ, mode_ == HaloMode::kInward, false); });
    return;
  }
  lattice.with_data([&](auto *A) { run_reverse(A, lattice.cell_count()); });
  if (mode_ == HaloMode::kAll) exchange_ghost_posts(lattice);
}

template <typename T>
void HaloExchange::run_reverse(T *data, std::size_t stride) {
  // Phase 0 (lbm_lattice.h): the odd sweep streamed, from owned nodes next to
  // a face, into slots A[k][g] of ghost cells g (c_k pointing out through the
  // face); they belong to the neighbour that owns g. Send them there.
  // Reverse dimension order (z, y, x) over whole padded layers: a value that
  // left through an edge or corner lands in the neighbour's ghost layer of a
  // later dimension and hops on; the wall ghost rows travel too (the
  // free-slip reflection of a node next to a block face reads its
  // neighbour's value there). A receiver's slots written here are never its
  // own nodes' output (their source node lies across the face), so nothing
  // valid is overwritten.
  const Indexer ix{static_cast<std::size_t>(n_[0] + 2),
                   static_cast<std::size_t>(n_[0] + 2) * static_cast<std::size_t>(n_[1] + 2)};
  const MPI_Datatype type = mpi_type<T>();
  for (int d = 2; d >= 0; --d) {
    const int *clo = out_lo_[d];  // leave through the lower face (c_d = -1)
    const int *chi = out_hi_[d];  // leave through the upper face (c_d = +1)
    const int lower = decomp_.neighbour_rank[d][0];
    const int upper = decomp_.neighbour_rank[d][1];
    int gl_lo[3], gl_hi[3], gu_lo[3], gu_hi[3], ol_lo[3], ol_hi[3], ou_lo[3], ou_hi[3];
    padded_layer_range(n_, d, -1, gl_lo, gl_hi);         // lower ghost layer
    padded_layer_range(n_, d, n_[d], gu_lo, gu_hi);      // upper ghost layer
    padded_layer_range(n_, d, 0, ol_lo, ol_hi);          // owned layer 0
    padded_layer_range(n_, d, n_[d] - 1, ou_lo, ou_hi);  // owned layer n-1
    if (lower == decomp_.rank || upper == decomp_.rank) {
      local_copy(data, stride, clo, 5, gl_lo, gl_hi, ou_lo, ix, false);
      local_copy(data, stride, chi, 5, gu_lo, gu_hi, ol_lo, ix, false);
      continue;
    }
    if (lower == MPI_PROC_NULL && upper == MPI_PROC_NULL) continue;
    MPI_Request req[4];
    int nreq = 0;
    const int tag_up = 2 * d + 1, tag_down = 2 * d;
    const std::size_t cells = padded_layer_cells(n_, d);
    T *rbuf_lo = reinterpret_cast<T *>(recv_[d][0].data());
    T *rbuf_hi = reinterpret_cast<T *>(recv_[d][1].data());
    T *sbuf_lo = reinterpret_cast<T *>(send_[d][0].data());
    T *sbuf_hi = reinterpret_cast<T *>(send_[d][1].data());
    if (lower != MPI_PROC_NULL)
      MPI_Irecv(rbuf_lo, static_cast<int>(cells * 5), type, lower, tag_up, comm_, &req[nreq++]);
    if (upper != MPI_PROC_NULL)
      MPI_Irecv(rbuf_hi, static_cast<int>(cells * 5), type, upper, tag_down, comm_, &req[nreq++]);
    if (lower != MPI_PROC_NULL) {
      const std::size_t count = pack(data, stride, clo, 5, gl_lo, gl_hi, ix, sbuf_lo);
      MPI_Isend(sbuf_lo, static_cast<int>(count), type, lower, tag_down, comm_, &req[nreq++]);
    }
    if (upper != MPI_PROC_NULL) {
      const std::size_t count = pack(data, stride, chi, 5, gu_lo, gu_hi, ix, sbuf_hi);
      MPI_Isend(sbuf_hi, static_cast<int>(count), type, upper, tag_up, comm_, &req[nreq++]);
    }
    MPI_Waitall(nreq, req, MPI_STATUSES_IGNORE);
    // from the lower neighbour's upper ghost (c_d = +1) into layer 0, from the
    // upper neighbour's lower ghost (c_d = -1) into layer n-1
    if (lower != MPI_PROC_NULL) unpack(data, stride, chi, 5, ol_lo, ol_hi, ix, rbuf_lo, false);
    if (upper != MPI_PROC_NULL) unpack(data, stride, clo, 5, ou_lo, ou_hi, ix, rbuf_hi, false);
  }
}

void HaloExchange::exchange_ghost_posts(Lattice &lattice) {
  // The 19 post-collision values of every ghost cell into the lattice's
  // ghost-post store, forward (x, y, z) as run(): layer cells that are owned
  // give lattice.post(), those already delivered by an earlier dimension
  // (ghost in a lower dimension) their ghost-post entry.
  const MPI_Datatype type = MPI_DOUBLE;
  for (int d = 0; d < 3; ++d) {
    const int lower = decomp_.neighbour_rank[d][0];
    const int upper = decomp_.neighbour_rank[d][1];
    int own_lo[3], own_lo_hi[3], own_hi[3], own_hi_hi[3];
    int gh_lo[3], gh_lo_hi[3], gh_hi[3], gh_hi_hi[3];
    layer_range(n_, d, 0, own_lo, own_lo_hi);
    layer_range(n_, d, n_[d] - 1, own_hi, own_hi_hi);
    layer_range(n_, d, -1, gh_lo, gh_lo_hi);
    layer_range(n_, d, n_[d], gh_hi, gh_hi_hi);
    auto pack_posts = [&](const int lo[3], const int hi[3], double *buf) {
      std::size_t p = 0;
      for (int z = lo[2]; z <= hi[2]; ++z)
        for (int y = lo[1]; y <= hi[1]; ++y)
          for (int x = lo[0]; x <= hi[0]; ++x) {
            const int xyz[3] = {x, y, z};
            if (lattice.in_ghost_layer(xyz)) {
              const double *g = lattice.ghost_post_slot(xyz);
              for (int j = 0; j < kQ; ++j) buf[p++] = g[j];
            } else {
              const std::size_t c = lattice.cell(x, y, z);
              for (int j = 0; j < kQ; ++j) buf[p++] = lattice.post(j, c);
            }
          }
      return p;
    };
    auto unpack_posts = [&](const int lo[3], const int hi[3], const double *buf) {
      std::size_t p = 0;
      for (int z = lo[2]; z <= hi[2]; ++z)
        for (int y = lo[1]; y <= hi[1]; ++y)
          for (int x = lo[0]; x <= hi[0]; ++x) {
            const int xyz[3] = {x, y, z};
            double *g = lattice.ghost_post_slot(xyz);
            for (int j = 0; j < kQ; ++j) g[j] = buf[p++];
          }
    };
    const std::size_t cells = layer_cells(n_, d);
    if (lower == decomp_.rank || upper == decomp_.rank) {
      post_buf_.resize(cells * kQ);
      pack_posts(own_hi, own_hi_hi, post_buf_.data());
      unpack_posts(gh_lo, gh_lo_hi, post_buf_.data());
      pack_posts(own_lo, own_lo_hi, post_buf_.data());
      unpack_posts(gh_hi, gh_hi_hi, post_buf_.data());
      continue;
    }
    if (lower == MPI_PROC_NULL && upper == MPI_PROC_NULL) continue;
    post_send_[0].resize(cells * kQ);
    post_send_[1].resize(cells * kQ);
    post_recv_[0].resize(cells * kQ);
    post_recv_[1].resize(cells * kQ);
    MPI_Request req[4];
    int nreq = 0;
    const int tag_up = 2 * d + 1, tag_down = 2 * d;
    const int count = static_cast<int>(cells * kQ);
    if (lower != MPI_PROC_NULL) MPI_Irecv(post_recv_[0].data(), count, type, lower, tag_up, comm_, &req[nreq++]);
    if (upper != MPI_PROC_NULL) MPI_Irecv(post_recv_[1].data(), count, type, upper, tag_down, comm_, &req[nreq++]);
    if (lower != MPI_PROC_NULL) {
      pack_posts(own_lo, own_lo_hi, post_send_[0].data());
      MPI_Isend(post_send_[0].data(), count, type, lower, tag_down, comm_, &req[nreq++]);
    }
    if (upper != MPI_PROC_NULL) {
      pack_posts(own_hi, own_hi_hi, post_send_[1].data());
      MPI_Isend(post_send_[1].data(), count, type, upper, tag_up, comm_, &req[nreq++]);
    }
    MPI_Waitall(nreq, req, MPI_STATUSES_IGNORE);
    if (lower != MPI_PROC_NULL) unpack_posts(gh_lo, gh_lo_hi, post_recv_[0].data());
    if (upper != MPI_PROC_NULL) unpack_posts(gh_hi, gh_hi_hi, post_recv_[1].data());
  }
  lattice.set_ghost_posts_valid(true);
}

void HaloExchange::exchange_node_types(Lattice &lattice) {
  check(lattice);
  run(lattice.node_type(), lattice.cell_count(), 1, false, true);
}

void HaloExchange::exchange_field(const Lattice &lattice, double *field, int ncomp) {
  check(lattice);
  if (ncomp < 1 || ncomp > kQ) throw std::invalid_argument("HaloExchange::exchange_field: ncomp must be 1..19");
  run(field, lattice.cell_count(), ncomp, false, false);
}

void HaloExchange::exchange_field(const Lattice &lattice, std::uint8_t *field, int ncomp) {
  check(lattice);
  if (ncomp < 1 || ncomp > kQ) throw std::invalid_argument("HaloExchange::exchange_field: ncomp must be 1..19");
  run(field, lattice.cell_count(), ncomp, false, false);
}

}  // namespace lbm
