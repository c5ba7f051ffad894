#include "core/Simulation.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "core/PairLaws.hpp"

namespace rheodem::core {

namespace {

using Clock = std::chrono::steady_clock;

// The explicit update of a damper of rate λ diverges for λ dt > 2 (docs/model.md §M8).
constexpr double kLubricationDampingLimit = 2.0;

// A NaN reduced with max would be lost: it travels as +inf, which fails every check the same way.
double not_nan(double v) {
  return std::isnan(v) ? std::numeric_limits<double>::infinity() : v;
}

// The ghost fields the pair kernel reads (core/PairForces.cpp pair_kernel), refreshed by the forward exchange:
// x always; v when a velocity-dependent force exists (the tangential contact history, §M5, or lubrication, §M6) or
// the step writes pair records (v_i − v_j); ω when the relative surface velocity enters (friction, or tangential
// lubrication from the surface velocity, §M4). The normal contact force reads x alone, and the kinetic stress only
// owned velocities. A new ghost read in the kernel must be added here.
FieldSet forward_fields(const SimulationParams& p, bool pair_records) {
  FieldSet fields = field_bit("x");
  if (p.contact.friction() || p.lubrication.enabled() || pair_records) fields |= field_bit("v");
  if (p.contact.friction() || (p.lubrication.tangential_enabled() && p.lubrication.surface_velocity))
    fields |= field_bit("omega");
  return fields;
}
static_assert((fields_of(kForward) & (field_bit("x") | field_bit("v") | field_bit("omega"))) == fields_of(kForward));

// Share of the interior rows computed while the forward exchange is in flight; the rest hides the reverse one.
constexpr double kForwardShare = 0.4;

class ScopedTimer {
 public:
  explicit ScopedTimer(double& sink) : sink_(sink), start_(Clock::now()) {}
  ~ScopedTimer() { sink_ += std::chrono::duration<double>(Clock::now() - start_).count(); }
  ScopedTimer(const ScopedTimer&) = delete;
  ScopedTimer& operator=(const ScopedTimer&) = delete;

 private:
  double& sink_;
  Clock::time_point start_;
};

}  // namespace

Simulation::Simulation(const SimulationParams& params, const Box& box, const std::vector<ParticleState>& particles,
                       const Communication& comm)
    : params_(params),
      box_(box),
      halo_(comm.halo),
      migration_(comm.migration),
      reductions_(comm.reductions),
      pair_routing_(comm.pair_results) {
  if (!(params_.dt > 0.0)) throw std::invalid_argument("time step must be positive");
  double r_max = 0.0;
  for (const auto& p : particles) {
    store_.add_owned(p);
    r_max = std::max(r_max, 0.5 * p.diameter);
  }
  r_max_ = reductions_.max_all(r_max);
  h_outer_ = params_.lubrication.enabled() ? params_.lubrication.h_outer : 0.0;
  check_box_size();
  rebuild();
  check_lubrication_damping(true);
  // The initial evaluation must not advance the tangential history: the first step's forces do that.
  compute_forces(false, HistoryUpdate::Hold);
  check_overlap(reductions_.max_all(force_stats_.max_overlap_fraction), true);
  snapshot_good_state();
}

Simulation::Simulation(const SimulationParams& params, const SimulationCheckpoint& state, const Communication& comm)
    : params_(params),
      box_(Box::from_state(state.rebuild_box)),
      halo_(comm.halo),
      migration_(comm.migration),
      reductions_(comm.reductions),
      pair_routing_(comm.pair_results) {
  if (!(params_.dt > 0.0)) throw std::invalid_argument("time step must be positive");
  const std::size_t n = state.particles.n_owned();
  store_ = state.particles;
  std::copy(state.x_rebuild.begin(), state.x_rebuild.end(), store_.x.begin());
  double r_max = 0.0;
  for (std::size_t i = 0; i < n; ++i) r_max = std::max(r_max, store_.radius[i]);
  r_max_ = reductions_.max_all(r_max);
  h_outer_ = params_.lubrication.enabled() ? params_.lubrication.h_outer : 0.0;
  check_box_size();
  history_cold_.insert(state.history.begin(), state.history.end());
  // The plans of the last rebuild, from its positions and box (no migration or sort: the particles are where that
  // rebuild left them), then the state of now on top.
  build_plans();
  rebuilds_ = state.rebuilds;
  step_ = state.step;
  box_ = Box::from_state(state.box);
  std::copy(state.particles.x.begin(), state.particles.x.end(), store_.x.begin());
  // The last evaluation's largest overlap belongs to the rank owning its pair's row particle (the one that would
  // have found it), so that exactly one rank names the pair if the check fails.
  bool worst_here = false;
  for (std::size_t i = 0; i < store_.size(); ++i) {
    if (store_.id[i] == state.worst_i_id && i < n) {
      force_stats_.worst_i = static_cast<std::uint32_t>(i);
      worst_here = true;
    }
    if (store_.id[i] == state.worst_j_id) force_stats_.worst_j = static_cast<std::uint32_t>(i);
  }
  force_stats_.max_overlap_fraction = worst_here ? state.max_overlap : 0.0;
  samples_ = state.samples;
  // The check the next step would make, made now: the restored state is only "good" once it passed.
  check_overlap(reductions_.max_all(force_stats_.max_overlap_fraction));
  snapshot_good_state();
}

SimulationCheckpoint Simulation::checkpoint() const {
  SimulationCheckpoint c;
  c.step = step_;
  c.rebuilds = rebuilds_;
  c.box = box_.state();
  c.rebuild_box = rebuild_box_.state();
  c.particles = store_.owned_copy();
  c.x_rebuild = rebuild_x_;
  // Every entry with any bit set (a −0.0 too), so that the restored list is the same bits.
  for (std::size_t i = 0; i < list_.rows(); ++i) {
    for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
      const Vec3& u = history_[k];
      if (std::signbit(u.x) || std::signbit(u.y) || std::signbit(u.z) || u.x != 0.0 || u.y != 0.0 || u.z != 0.0)
        c.history.push_back({pair_key(store_.id[i], store_.id[list_.neighbor(k)]), u});
    }
  }
  c.max_overlap = force_stats_.max_overlap_fraction;
  if (force_stats_.worst_i < store_.size()) c.worst_i_id = store_.id[force_stats_.worst_i];
  if (force_stats_.worst_j < store_.size()) c.worst_j_id = store_.id[force_stats_.worst_j];
  c.samples = samples_;
  return c;
}

void Simulation::check_box_size() const {
  // The x faces come closest at |tilt| = Lx/2 (just after a flip): the box must hold the cut-off at any tilt.
  const Vec3& L = box_.lengths();
  const double tilt_max = params_.shear_rate != 0.0 ? 0.5 * L.x : std::abs(box_.tilt());
  const double spacing = std::min({L.x / std::sqrt(1.0 + (tilt_max / L.y) * (tilt_max / L.y)), L.y, L.z});
  if (!(2.0 * list_cutoff() < spacing)) {
    std::ostringstream msg;
    msg << "box too small: the smallest face spacing " << spacing << " (at the largest tilt) must exceed twice the "
        << "neighbour-list cut-off " << list_cutoff() << "; make the box larger or run.skin smaller";
    throw std::invalid_argument(msg.str());
  }
}

void Simulation::snapshot_good_state() {
  last_good_ = owned_state();
  last_good_box_ = box_;
  last_good_step_ = step_;
}

double Simulation::list_cutoff() const {
  return NeighborList::max_cutoff(r_max_, h_outer_, params_.skin);
}

void Simulation::rebuild() {
  ScopedTimer timer(timers_.neighbor);
  // Cold form of the contact history: only pairs in contact carry any.
  history_cold_.clear();
  for (std::size_t i = 0; i < list_.rows(); ++i) {
    for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
      if (history_[k].x != 0.0 || history_[k].y != 0.0 || history_[k].z != 0.0)
        history_cold_.emplace(pair_key(store_.id[i], store_.id[list_.neighbor(k)]), history_[k]);
    }
  }

  // Work per owned particle for a load-balancing decomposition: its list row (the pairs it evaluates) plus the
  // per-particle share of integration and exchange, about half a pair evaluation (bench/README.md phase times);
  // in units of a quarter pair.
  particle_work_.resize(store_.n_owned());
  for (std::size_t i = 0; i < store_.n_owned(); ++i)
    particle_work_[i] = 2 + 4 * static_cast<std::int64_t>(i < list_.rows() ? list_.end(i) - list_.begin(i) : 0);
  store_.clear_ghosts();
  order_changed_ = true;  // the forces of the last kick no longer line up with the owned spheres
  migration_.migrate(store_, box_, history_cold_, particle_work_);
  if (params_.sort_every > 0 && rebuilds_ % static_cast<std::int64_t>(params_.sort_every) == 0) {
    store_.permute_owned(NeighborList::spatial_order(store_, box_, list_cutoff()));
  }
  build_plans();
  ++rebuilds_;
}

namespace {

/// Largest eigenvalue of the symmetric 3×3 matrix with diagonal d and off-diagonal (xy, xz, yz) o (Smith 1961).
double largest_eigenvalue(const Vec3& d, const Vec3& o) {
  const double q = (d.x + d.y + d.z) / 3.0;
  const double p1 = o.x * o.x + o.y * o.y + o.z * o.z;
  const double p2 = (d.x - q) * (d.x - q) + (d.y - q) * (d.y - q) + (d.z - q) * (d.z - q) + 2.0 * p1;
  if (p2 <= 0.0) return q;
  const double p = std::sqrt(p2 / 6.0);
  const double bx = (d.x - q) / p, by = (d.y - q) / p, bz = (d.z - q) / p;
  const double ox = o.x / p, oy = o.y / p, oz = o.z / p;
  const double det = bx * (by * bz - oz * oz) - ox * (ox * bz - oz * oy) + oy * (ox * oz - by * oy);
  const double phi = std::acos(std::clamp(0.5 * det, -1.0, 1.0)) / 3.0;
  return q + 2.0 * p * std::cos(phi);
}

}  // namespace

void Simulation::check_lubrication_damping(bool defer) {
  // Explicit damping diverges when λ dt > 2, λ the largest eigenvalue of M⁻¹C, C the lubrication resistance
  // (docs/model.md §M8, Eqs. M8.1-M8.2). Bounds, from each sphere's block A_i = Σ_j c_ij n nᵀ:
  //   upper (Gershgorin, the row sums):   λ ≤ max_i 2 tr(A_i) / m_i
  //   lower (Rayleigh quotients of one sphere alone, and of one pair's relative motion):
  //                                       λ ≥ max(max_i λ_max(A_i) / m_i, max_pairs c_ij (1/m_i + 1/m_j))
  // A lower bound above 2/dt is certain divergence and stops the run; the upper one is reported. A_i travels through
  // the force (diagonal) and torque (off-diagonal) slots and the reverse exchange, since a pair is listed on one rank
  // only; forces are zeroed and recomputed right after every rebuild.
  // Implicit lubrication (§M16) is stable at any damping rate: no bound applies.
  if (!params_.lubrication.enabled() || implicit_lubrication()) return;
  ScopedTimer timer(timers_.neighbor);  // part of the rebuild
  std::fill(store_.force.begin(), store_.force.end(), Vec3{});
  std::fill(store_.torque.begin(), store_.torque.end(), Vec3{});
  double worst_pair = 0.0;
  for (std::size_t i = 0; i < list_.rows(); ++i) {
    for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
      const std::uint32_t j = list_.neighbor(k);
      const PairGeometry g = make_geometry(store_.x[i] - store_.x[j], store_.radius[i], store_.radius[j]);
      const double c = lubrication_damping(g, params_.lubrication);
      if (c == 0.0) continue;
      const Vec3 diagonal = c * Vec3{g.n.x * g.n.x, g.n.y * g.n.y, g.n.z * g.n.z};
      const Vec3 off = c * Vec3{g.n.x * g.n.y, g.n.x * g.n.z, g.n.y * g.n.z};
      store_.force[i] += diagonal;
      store_.force[j] += diagonal;
      store_.torque[i] += off;
      store_.torque[j] += off;
      worst_pair = std::max(worst_pair, c * (store_.inv_mass[i] + store_.inv_mass[j]));
    }
  }
  halo_.reverse(store_);
  double bounds[2] = {worst_pair, 0.0};  // lower, upper (× dt below)
  std::size_t worst_i = 0;
  double worst_single = 0.0;
  for (std::size_t i = 0; i < store_.n_owned(); ++i) {
    const Vec3& d = store_.force[i];
    const double single = largest_eigenvalue(d, store_.torque[i]) * store_.inv_mass[i];
    if (single > worst_single) {
      worst_single = single;
      worst_i = i;
    }
    bounds[1] = std::max(bounds[1], 2.0 * (d.x + d.y + d.z) * store_.inv_mass[i]);
  }
  bounds[0] = std::max(bounds[0], worst_single);
  const double local_lower = bounds[0] * params_.dt;
  reductions_.max_all(bounds);
  const double lower = bounds[0] * params_.dt, upper = bounds[1] * params_.dt;
  max_lubrication_damping_dt_ = std::max(max_lubrication_damping_dt_, upper);
  max_lubrication_damping_lower_dt_ = std::max(max_lubrication_damping_lower_dt_, lower);
  if (!(lower > kLubricationDampingLimit)) return;
  const bool here = local_lower == lower;
  std::ostringstream msg;
  msg << "unstable at step " << step_ << ": ";
  if (here && worst_single * params_.dt == lower) msg << "particle " << store_.id[worst_i] << " ";
  msg << "has a lubrication damping mode of rate at least lambda = " << bounds[0]
      << " (docs/model.md M8), lambda dt = " << lower << " > " << kLubricationDampingLimit
      << ": the explicit update of the lubrication forces diverges; "
      << "lower run.dt below " << kLubricationDampingLimit / bounds[0] << " or leave it automatic";
  if (defer)
    deferred_instability_.emplace(msg.str(), here);
  else
    throw InstabilityError(msg.str(), here);
}

void Simulation::build_plans() {
  halo_.build(store_, box_, list_cutoff());
  list_.build(store_, box_, h_outer_, params_.skin);

  history_.assign(list_.size(), Vec3{});
  if (!history_cold_.empty()) {
    for (std::size_t i = 0; i < store_.n_owned(); ++i) {
      for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
        const auto it = history_cold_.find(pair_key(store_.id[i], store_.id[list_.neighbor(k)]));
        if (it != history_cold_.end()) history_[k] = it->second;
      }
    }
  }

  if (params_.deterministic) build_gather_plan();

  reference_fractional_.resize(store_.n_owned());
  for (std::size_t i = 0; i < store_.n_owned(); ++i) reference_fractional_[i] = box_.to_fractional(store_.x[i]);
  reference_strain_ = box_.total_strain();
  rebuild_x_.assign(store_.x.begin(), store_.x.begin() + static_cast<std::ptrdiff_t>(store_.n_owned()));
  rebuild_box_ = box_;
}

namespace {
constexpr std::uint32_t kPartnerBit = 0x80000000u;
}

void Simulation::build_gather_plan() {
  // Every list entry k = (i, j) acts on i with +F_k and on j with −F_k: directly when j is owned or a periodic
  // image of an owned particle, through the owner's rank when j is a ghost of a remote particle (those results are
  // appended after the list's, in the order the exchange delivers them). Ordering each particle's entries by the
  // partner's id makes its force sum independent of memory order and of the decomposition.
  const std::size_t n = store_.n_owned();
  if (list_.size() >= kPartnerBit) throw std::length_error("neighbour list too long for the gather plan");
  constexpr std::uint32_t kRemote = 0xffffffffu;
  std::vector<std::uint32_t> target(list_.size());  // owned particle receiving the −F_k share, or kRemote
  std::vector<std::pair<std::uint32_t, std::int64_t>> outgoing;
  remote_entries_.clear();
  for (std::size_t i = 0; i < list_.rows(); ++i) {
    for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
      const std::uint32_t j = list_.neighbor(k);
      std::int64_t owner = j;
      if (j >= n) owner = halo_.ghost_source(j - n);
      if (owner < 0) {
        target[k] = kRemote;
        outgoing.push_back({static_cast<std::uint32_t>(j - n), store_.id[i]});
        remote_entries_.push_back(k);
      } else {
        target[k] = static_cast<std::uint32_t>(owner);
      }
    }
  }
  const auto incoming = pair_routing_.plan(outgoing);
  pair_results_.force.resize(list_.size() + incoming.size());
  pair_results_.arm.resize(list_.size() + incoming.size());

  std::vector<std::uint32_t> count(n + 1, 0);
  for (std::size_t i = 0; i < list_.rows(); ++i) {
    for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
      ++count[i + 1];
      if (target[k] != kRemote) ++count[target[k] + 1];
    }
  }
  for (const auto& share : incoming) ++count[share.owned_index + 1];
  gather_offsets_.assign(n + 1, 0);
  for (std::size_t p = 0; p < n; ++p) gather_offsets_[p + 1] = gather_offsets_[p] + count[p + 1];
  gather_entries_.resize(gather_offsets_[n]);
  std::vector<std::int64_t> partner(gather_offsets_[n]);
  std::vector<std::uint32_t> fill(gather_offsets_.begin(), gather_offsets_.end() - 1);
  for (std::size_t i = 0; i < list_.rows(); ++i) {
    for (std::uint32_t k = list_.begin(i); k < list_.end(i); ++k) {
      partner[fill[i]] = store_.id[list_.neighbor(k)];
      gather_entries_[fill[i]++] = k;
      if (target[k] == kRemote) continue;
      partner[fill[target[k]]] = store_.id[i];
      gather_entries_[fill[target[k]]++] = k | kPartnerBit;
    }
  }
  for (std::size_t m = 0; m < incoming.size(); ++m) {
    const std::uint32_t p = incoming[m].owned_index;
    partner[fill[p]] = incoming[m].partner_id;
    gather_entries_[fill[p]++] = static_cast<std::uint32_t>(list_.size() + m) | kPartnerBit;
  }
  std::vector<std::uint32_t> order, sorted;
  for (std::size_t p = 0; p < n; ++p) {
    const std::uint32_t b = gather_offsets_[p], e = gather_offsets_[p + 1];
    order.resize(e - b);
    for (std::uint32_t q = b; q < e; ++q) order[q - b] = q;
    std::sort(order.begin(), order.end(), [&](std::uint32_t x, std::uint32_t y) { return partner[x] < partner[y]; });
    sorted.resize(order.size());
    for (std::size_t q = 0; q < order.size(); ++q) sorted[q] = gather_entries_[order[q]];
    std::copy(sorted.begin(), sorted.end(), gather_entries_.begin() + b);
  }
}

void Simulation::gather_pair_results(PairResults& results) {
  const Vec3* __restrict force = results.force.data();
  const Vec3* __restrict arm = results.arm.data();
  for (std::size_t p = 0; p < store_.n_owned(); ++p) {
    Vec3 f{}, a{};
    for (std::uint32_t q = gather_offsets_[p]; q < gather_offsets_[p + 1]; ++q) {
      const std::uint32_t e = gather_entries_[q];
      const std::uint32_t k = e & ~kPartnerBit;
      if (e & kPartnerBit)
        f -= force[k];
      else
        f += force[k];
      a += arm[k];
    }
    store_.force[p] = f;
    store_.torque[p] = store_.radius[p] * a;
  }
}

void Simulation::compute_forces(bool tally, HistoryUpdate history_update, bool overlap_halo) {
  double waited = 0.0;  // time in the overlapped exchanges, inside the force phase: booked as comm
  bool reversed = false;
  {
    ScopedTimer timer(timers_.force);
    if (implicit_lubrication()) {
      implicit_.keep_last_kick(store_, history_update == HistoryUpdate::Advance && !order_changed_);
    }
    order_changed_ = false;
    std::fill(store_.force.begin(), store_.force.end(), Vec3{});
    std::fill(store_.torque.begin(), store_.torque.end(), Vec3{});
    if (tally) {
      tally_ = PairTally{};
      if (record_pairs_) {
        pair_records_.clear();
        tally_.records = &pair_records_;
        record_pairs_ = false;
      }
    }
    const KernelVariant variant = kernel_variant(params_, tally);
    PairTally* tally_out = tally ? &tally_ : nullptr;
    if (overlap_halo) {
      // Interior rows [0, k) hide the forward exchange; the ghost partners follow; then, in the non-deterministic
      // kernel, the ghost forces travel back while the interior rows [k, n) are computed.
      const bool overlap_reverse = !params_.deterministic;
      const std::size_t split_row =
          overlap_reverse ? static_cast<std::size_t>(kForwardShare * static_cast<double>(store_.n_owned()))
                          : store_.n_owned();
      auto progress = [](void* halo) { static_cast<HaloPlan*>(halo)->progress(); };
      PairForceStats part[3];
      compute_pair_forces(variant, store_, list_, history_, params_, tally_out, part[0], &pair_results_,
                          {PairRange::Interior, 0, split_row, progress, &halo_}, history_update);
      {
        ScopedTimer comm_timer(waited);
        halo_.end_forward(store_, box_);
      }
      compute_pair_forces(variant, store_, list_, history_, params_, tally_out, part[1], &pair_results_,
                          {PairRange::Boundary}, history_update);
      if (overlap_reverse) {
        {
          ScopedTimer comm_timer(waited);
          halo_.begin_reverse(store_);
        }
        compute_pair_forces(variant, store_, list_, history_, params_, tally_out, part[2], &pair_results_,
                            {PairRange::Interior, split_row, store_.n_owned(), progress, &halo_}, history_update);
        {
          ScopedTimer comm_timer(waited);
          halo_.end_reverse(store_);
        }
      }
      force_stats_ = part[0];
      for (const PairForceStats& p : {part[1], part[2]})
        if (p.max_overlap_fraction > force_stats_.max_overlap_fraction || std::isnan(p.max_overlap_fraction))
          force_stats_ = p;
      reversed = overlap_reverse;
    } else {
      compute_pair_forces(variant, store_, list_, history_, params_, tally_out, force_stats_, &pair_results_, {},
                          history_update);
    }
    if (params_.deterministic) sum_pair_results(pair_results_);
  }
  timers_.force -= waited;
  timers_.comm += waited;
  if (!params_.deterministic && !reversed) {
    ScopedTimer timer(timers_.comm);
    halo_.reverse(store_);
  }
  // The initial evaluation (Hold) precedes the first half kick alone, so its solve is for half a step.
  if (implicit_lubrication())
    solve_lubrication(history_update == HistoryUpdate::Hold ? 0.5 * params_.dt : params_.dt, tally);
}

void Simulation::sum_pair_results(PairResults& results) {
  const std::size_t full = pair_results_.force.size();  // list entries + incoming remote shares (build_gather_plan)
  if (results.force.size() < full) results.force.resize(full);
  if (results.arm.size() < full) results.arm.resize(full);
  if (reductions_.size() > 1) {
    ScopedTimer comm_timer(timers_.comm);
    remote_force_.resize(remote_entries_.size());
    remote_arm_.resize(remote_entries_.size());
    for (std::size_t e = 0; e < remote_entries_.size(); ++e) {
      remote_force_[e] = results.force[remote_entries_[e]];
      remote_arm_[e] = results.arm[remote_entries_[e]];
    }
    pair_routing_.exchange(remote_force_, remote_arm_, results.force.data() + list_.size(),
                           results.arm.data() + list_.size());
  }
  gather_pair_results(results);  // shares of remote particles went to their owners instead of a reverse exchange
}

void Simulation::solve_lubrication(double h, bool tally) {
  ScopedTimer timer(timers_.force);
  ImplicitLubrication::Gather gather;
  if (params_.deterministic) gather = [this](PairResults& r) { sum_pair_results(r); };
  implicit_.solve(store_, list_, box_, params_, halo_, reductions_, gather, h, tally ? &tally_ : nullptr);
}

void Simulation::check_overlap(double global_max_overlap, bool initial) const {
  if (global_max_overlap <= params_.max_overlap) return;  // false for NaN too
  const bool here = force_stats_.max_overlap_fraction == global_max_overlap;
  std::ostringstream msg;
  if (!initial) msg << "unstable at step " << step_ << ": ";
  if (here) {
    msg << "particles " << store_.id[force_stats_.worst_i] << " and " << store_.id[force_stats_.worst_j] << " ";
  }
  msg << "overlap by " << global_max_overlap << " d_ij (limit run.max_overlap = " << params_.max_overlap << ")";
  if (initial) {
    msg << " in the initial state, before any step: a random packing above its jamming density (packing.phi about "
        << "0.64) cannot avoid overlaps, and explicit particles must not overlap; lower packing.phi, move the "
        << "particles apart or raise run.max_overlap";
  } else {
    msg << "; the time step (dt = " << params_.dt << ") is likely too large for the contact stiffness or the shear "
        << "rate too close to the soft limit";
  }
  throw InstabilityError(msg.str(), here || (reductions_.rank() == 0 && !std::isfinite(global_max_overlap)));
}

void Simulation::step() {
  // The initial state's damping check fails at the first step, so that the run keeps that state as its last good one.
  if (deferred_instability_) throw *deferred_instability_;
  const bool sampling = params_.sample_every > 0 && (step_ + 1) % static_cast<std::int64_t>(params_.sample_every) == 0;
  const Drift drift = kick_and_drift();
  ++step_;
  const double criterion = agree_on_step(drift);
  const bool rebuilding = drift.flipped || criterion > params_.skin;
  if (drift.flipped) {
    // Keep unwrapped positions x + H·image: the flip changed a2 by ∓a1, so each y crossing now counts ±1 in x.
    const std::int32_t sign = params_.shear_rate > 0.0 ? 1 : -1;
    for (std::size_t i = 0; i < store_.n_owned(); ++i) store_.image[i].x += sign * store_.image[i].y;
  }
  if (rebuilding) {
    rebuild();
    check_lubrication_damping(false);
    compute_forces(sampling, HistoryUpdate::Advance);
  } else {
    forward_and_compute_forces(sampling);
  }
  {
    ScopedTimer timer(timers_.integrate);
    kick();  // migration in rebuild() may have changed the owned set: kick what is owned now
  }
  if (sampling) sample();
  record_pairs_ = false;  // a request for a step that did not sample (no tally) lapses with it
  if (rebuilding) {
    // A consistent state (x, v, ω at the same time); it becomes the last good one once the next step has checked
    // the overlaps of its forces.
    pending_.particles = owned_state();
    pending_.box = box_;
    pending_.step = step_;
    pending_good_ = true;
  }
}

void Simulation::kick() {
  // v += (dt/2) F/m, ω += (dt/2) τ/I (velocity Verlet, docs/model.md §M8).
  const double half_dt = 0.5 * params_.dt;
  for (std::size_t i = 0; i < store_.n_owned(); ++i) {
    store_.v[i] += (half_dt * store_.inv_mass[i]) * store_.force[i];
    store_.omega[i] += (half_dt * store_.inv_inertia[i]) * store_.torque[i];
  }
}

Simulation::Drift Simulation::kick_and_drift() {
  ScopedTimer timer(timers_.integrate);
  kick();
  // Displacements are measured against the reference carried by the affine flow of the box before any flip
  // (a flip changes fractional coordinates, not positions, and forces a rebuild anyway).
  const Box affine = box_.advanced(params_.dt);
  Drift drift;
  drift.flipped = box_.advance(params_.dt);
  double max_disp2 = 0.0;
  for (std::size_t i = 0; i < store_.n_owned(); ++i) {
    store_.x[i] += params_.dt * store_.v[i];
    const double d2 = norm2(store_.x[i] - affine.from_fractional(reference_fractional_[i]));
    if (!(d2 <= max_disp2)) {  // also catches NaN
      max_disp2 = d2;
      drift.worst = i;
    }
  }
  drift.max_displacement = std::sqrt(max_disp2);
  return drift;
}

double Simulation::agree_on_step(const Drift& drift) {
  // One reduction per step carries the rebuild criterion, the largest displacement and the last step's largest
  // overlap, so every rank takes the same decisions and stops together.
  const double local_disp = drift.max_displacement;
  const double affine = std::abs(box_.total_strain() - reference_strain_) * list_cutoff();
  double reduced[5] = {not_nan(2.0 * local_disp + affine), not_nan(local_disp),
                       not_nan(force_stats_.max_overlap_fraction), posted_.stop ? 1.0 : 0.0,
                       posted_.checkpoint ? 1.0 : 0.0};
  {
    ScopedTimer timer(timers_.comm);
    reductions_.max_all(reduced);
  }
  agreed_ = {reduced[3] > 0.0, reduced[4] > 0.0};
  posted_ = {};
  check_overlap(reduced[2]);
  if (pending_good_) {  // the state saved at the end of the last rebuild step has now passed its overlap check
    std::swap(last_good_, pending_.particles);
    last_good_box_ = pending_.box;
    last_good_step_ = pending_.step;
    pending_good_ = false;
  }
  check_displacement(drift, reduced[1]);
  return reduced[0];
}

void Simulation::check_displacement(const Drift& drift, double global_max_displacement) const {
  if (std::isfinite(global_max_displacement) && global_max_displacement <= params_.skin) return;
  const bool here = not_nan(drift.max_displacement) == global_max_displacement;
  std::ostringstream msg;
  msg << "unstable at step " << step_ << ": ";
  if (here) {
    const Vec3& v = store_.v[drift.worst];
    msg << "particle " << store_.id[drift.worst] << " moved " << drift.max_displacement
        << " d since the last neighbour-list build (velocity " << v.x << ", " << v.y << ", " << v.z << "), ";
  } else {
    msg << "a particle moved " << global_max_displacement << " d since the last neighbour-list build, ";
  }
  msg << "more than the skin " << params_.skin << " in one step or not finite; the time step (dt = " << params_.dt
      << ") is likely too large";
  throw InstabilityError(msg.str(), here);
}

void Simulation::forward_and_compute_forces(bool sampling) {
  const FieldSet fields = forward_fields(params_, sampling && record_pairs_);
  if (reductions_.size() == 1) {  // every ghost is a periodic self-image: nothing to wait for
    {
      ScopedTimer timer(timers_.comm);
      halo_.forward(store_, box_, fields);
    }
    compute_forces(sampling, HistoryUpdate::Advance);
    return;
  }
  {
    ScopedTimer timer(timers_.comm);
    halo_.begin_forward(store_, box_, fields);
  }
  compute_forces(sampling, HistoryUpdate::Advance, true);
}

void Simulation::sample() {
  // σ^V = −(1/V) Σ m v'v' with v' = v − u(y); pair parts −(1/V) Σ r ⊗ F (Eq. 3, tension positive). The kinetic
  // energies of the balance (§M15) use the same peculiar velocities.
  Tensor3 kinetic;
  double kinetic_energy[2] = {0.0, 0.0};  // translational (peculiar), rotational
  for (std::size_t i = 0; i < store_.n_owned(); ++i) {
    const Vec3 vp = store_.v[i] - box_.streaming_velocity(store_.x[i].y);
    kinetic.add_outer((1.0 / store_.inv_mass[i]) * vp, vp);
    kinetic_energy[0] += 0.5 * norm2(vp) / store_.inv_mass[i];
    kinetic_energy[1] += 0.5 * norm2(store_.omega[i]) / store_.inv_inertia[i];
  }
  const PairEnergy& pair = tally_.energy;
  double buffer[36];
  std::copy(tally_.contact.t.begin(), tally_.contact.t.end(), buffer);
  std::copy(tally_.fluid.t.begin(), tally_.fluid.t.end(), buffer + 9);
  std::copy(kinetic.t.begin(), kinetic.t.end(), buffer + 18);
  buffer[27] = static_cast<double>(tally_.contacts);
  buffer[28] = static_cast<double>(tally_.lubricated);
  const double energy_terms[7] = {pair.lubrication_normal, pair.lubrication_tangential, pair.sliding,
                                  kinetic_energy[0],       kinetic_energy[1],           pair.elastic_normal,
                                  pair.elastic_tangential};
  std::copy(std::begin(energy_terms), std::end(energy_terms), buffer + 29);
  reductions_.sum_all(buffer);

  StressSample s;
  s.step = step_;
  s.time = time();
  s.strain = box_.total_strain();
  const double scale = -1.0 / box_.volume();
  for (std::size_t k = 0; k < 9; ++k) {
    s.contact.t[k] = scale * buffer[k];
    s.fluid.t[k] = scale * buffer[9 + k];
    s.kinetic.t[k] = scale * buffer[18 + k];
  }
  s.contacts = static_cast<std::int64_t>(buffer[27]);
  s.lubricated = static_cast<std::int64_t>(buffer[28]);
  EnergySample& e = s.energy;
  e.dissipation_lubrication_normal = buffer[29];
  e.dissipation_lubrication_tangential = buffer[30];
  e.dissipation_sliding = buffer[31];
  e.kinetic_translational = buffer[32];
  e.kinetic_rotational = buffer[33];
  e.elastic_normal = buffer[34];
  e.elastic_tangential = buffer[35];
  e.power_in = boundary_power(s.total());
  samples_.push_back(s);
}

double Simulation::boundary_power(const Tensor3& total_stress) const {
  // The work of the Lees–Edwards boundary per unit time, γ̇ V σ_yx (docs/model.md §M15, Eq. M15.1): σ_yx, not σ_xy,
  // because the pair virial Σ r ⊗ F is not symmetric with tangential forces and the balance takes r_y F_x.
  return box_.shear_rate() * box_.volume() * total_stress(1, 0);
}

std::vector<ParticleState> Simulation::owned_state() const {
  std::vector<ParticleState> out;
  out.reserve(store_.n_owned());
  for (std::size_t i = 0; i < store_.n_owned(); ++i) out.push_back(store_.state(i));
  return out;
}

Vec3 Simulation::owned_momentum() const {
  Vec3 p;
  for (std::size_t i = 0; i < store_.n_owned(); ++i) p += (1.0 / store_.inv_mass[i]) * store_.v[i];
  return p;
}

}  // namespace rheodem::core
