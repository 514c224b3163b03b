/* roughcharge LIGGGHTS client: see fix_roughcharge.h. */

#include "fix_roughcharge.h"

#include "atom.h"
#include "comm.h"
#include "error.h"
#include "fix_property_atom.h"
#include "fix_wall_gran.h"
#include "force.h"
#include "modify.h"
#include "neigh_list.h"
#include "neighbor.h"
#include "pair.h"
#include "primitive_wall.h"
#include "update.h"

#include "roughcharge_table.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <mpi.h>

using namespace LAMMPS_NS;
using namespace FixConst;

FixRoughCharge::FixRoughCharge(LAMMPS *lmp, int narg, char **arg)
    : Fix(lmp, narg, arg), table_(NULL), pair_table_(NULL), property_(NULL), log_(NULL),
      built_ncalls_(-1), built_nlocal_(-1), built_nall_(-1), built_(false), record_(false), margin_(-1),
      margin_used_(0), n_wall_(0), n_pair_(0), n_skipped_(0), wall_charge_(0), n_refresh_(0),
      n_builds_(0), time_s_(0) {
  std::string log_path;
  for (int k = 3; k < narg; ++k) {
    if (strcmp(arg[k], "table") == 0 && k + 1 < narg) {
      table_path_ = arg[++k];
    } else if (strcmp(arg[k], "property") == 0 && k + 1 < narg) {
      property_name_ = arg[++k];
    } else if (strcmp(arg[k], "log") == 0 && k + 1 < narg) {
      log_path = arg[++k];
    } else if (strcmp(arg[k], "pair") == 0 && k + 1 < narg) {
      pair_path_ = arg[++k];
    } else if (strcmp(arg[k], "margin") == 0 && k + 1 < narg) {
      char *end = NULL;
      margin_ = strtod(arg[++k], &end);
      if (end == arg[k] || *end != '\0' || !(margin_ >= 0))
        error->fix_error(FLERR, this, "margin: expected a length >= 0 (m)");
    } else if (strcmp(arg[k], "wall") == 0 && k + 1 < narg) {
      while (k + 1 < narg && strcmp(arg[k + 1], "table") && strcmp(arg[k + 1], "property") &&
             strcmp(arg[k + 1], "log") && strcmp(arg[k + 1], "pair") &&
             strcmp(arg[k + 1], "margin"))
        wall_ids_.push_back(arg[++k]);
    } else {
      error->fix_error(FLERR, this,
                       "expected: table FILE property NAME wall WFIX... [pair FILE] [log FILE] [margin M]");
    }
  }
  if (table_path_.empty()) error->fix_error(FLERR, this, "keyword table FILE.rctable is required");
  if (property_name_.empty())
    error->fix_error(FLERR, this, "keyword property NAME (a fix property/atom) is required");
  if (comm->nprocs != 1) error->fix_error(FLERR, this, "runs on one MPI rank only");

  char err[512];
  table_ = rc_table_open(table_path_.c_str(), err, sizeof err);
  if (table_ == NULL) error->fix_error(FLERR, this, err);
  if (strcmp(rc_table_collision(table_), "particle-wall") != 0)
    error->fix_error(FLERR, this, "table: not a particle-wall table (use pair FILE for that)");
  if (!pair_path_.empty() && pair_path_ != "none") {
    pair_table_ = rc_table_open(pair_path_.c_str(), err, sizeof err);
    if (pair_table_ == NULL) error->fix_error(FLERR, this, err);
    if (strcmp(rc_table_collision(pair_table_), "particle-particle") != 0)
      error->fix_error(FLERR, this, "pair: not a particle-particle table");
  }
  if (!log_path.empty() && log_path != "none") {
    log_ = fopen(log_path.c_str(), "w");
    if (log_ == NULL) error->fix_error(FLERR, this, "cannot open the log file");
    fprintf(log_,
            "# roughcharge impacts (SI units); table %s; pair table %s\n"
            "# W step tag wall u_n_m_s radius_m q_before_C dq_C area_m2 q_after_C\n"
            "# P step tag_a tag_b u_n_m_s radius_a_m radius_b_m q_a_C q_b_C dq_a_C dq_b_C\n",
            rc_table_id(table_), pair_table_ ? rc_table_id(pair_table_) : "none");
  }
  vector_flag = 1;
  size_vector = 8;
  global_freq = 1;
  extvector = 0;
}

FixRoughCharge::~FixRoughCharge() {
  if (log_) fclose(log_);
  rc_table_close(table_);
  rc_table_close(pair_table_);
}

int FixRoughCharge::setmask() { return POST_FORCE; }

void FixRoughCharge::init() {
  if (!atom->radius_flag) error->fix_error(FLERR, this, "needs atom_style sphere (radius)");
  property_ = modify->find_fix_property(property_name_.c_str(), "property/atom", "scalar", 0, 0,
                                        style);
  if (property_ == NULL)
    error->fix_error(FLERR, this, "no scalar fix property/atom with that variable name");
  walls_.clear();
  for (size_t w = 0; w < wall_ids_.size(); ++w) {
    Fix *f = modify->find_fix_id(wall_ids_[w].c_str());
    FixWallGran *wall = dynamic_cast<FixWallGran *>(f);
    if (wall == NULL) error->fix_error(FLERR, this, "wall: not the ID of a fix wall/gran");
    PrimitiveWall *pw = wall->primitiveWall();
    if (pw == NULL) error->fix_error(FLERR, this, "wall: only primitive walls are supported");
    walls_.push_back(pw);
    if (walls_.size() > 32) error->fix_error(FLERR, this, "at most 32 walls");
  }
  if (force->pair == NULL) error->fix_error(FLERR, this, "needs a granular pair style");
  // the candidates are built again for each run (walls, group or skin may have changed)
  margin_used_ = margin_ >= 0 ? margin_ : 0.25 * neighbor->skin;
  built_ = false;
}

void FixRoughCharge::setup(int) { detect(false); }

void FixRoughCharge::post_force(int) {
  // the time spent here: the fix's cost, robust against other load (a few microseconds a
  // step, rarely pre-empted), unlike the difference of two runs' CPU times
  const std::chrono::steady_clock::time_point t0 = std::chrono::steady_clock::now();
  detect(true);
  time_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/* Finding the new contacts without a second pair loop each step.

   A contact is new at step n if its overlap test (a wall: resolveContact(x_i, r_i) < 0; a
   pair: |x_a - x_b|^2 < (r_a + r_b)^2) holds at step n and did not at step n - 1. What can
   touch are the atoms of each wall's neighbour list and the pairs of the pair style's
   neighbour list (LIGGGHTS' lists hold all of them until it re-neighbours); testing all of
   them each step, as the fix first did, costs as much as the pair style's own loop.

   So each atom keeps a reference position x0_i, and each entry (pair or atom-wall) is
   classified at the reference positions with the margin M: a pair with
   |x0_a - x0_b| >= r_a + r_b + M is apart, one with |x0_a - x0_b| < r_a + r_b - M touches,
   the others are candidates; an atom-wall entry is apart for resolveContact(x0_i) >= M/2,
   touches for < -M/2. Each step, the atoms that moved by d_i >= M/2 (1 - 1e-6) from x0_i
   take x_i as their reference and their entries are classified again; every other atom has
   d_i < M/2, so the distance of an entry not classified again has changed by less than the
   margin of its class (a pair: by d_a + d_b < M; a wall: by d_i < M/2, since the distance to
   a plane or a cylinder changes by at most the displacement, and primitive walls do not
   move): an entry that is apart is still apart, one that touches still touches, and only the
   candidates need the overlap test. The 1e-6 M kept back is orders of magnitude above the
   rounding of these distances. With M = 0 every atom is classified again each step, with
   the overlap tests themselves: the full pass. An entry's
   state at the previous step is kept (a candidate's in it, the others' by their class); a
   contact is new when an entry that did not touch then touches now, whether the candidates'
   test or a new class says so. All entries are built again (x0 = x, the states carried over
   by tag) when LIGGGHTS has re-neighboured, the atom counts or a radius changed, and at the
   start of each run. The new contacts are charged in the order of the neighbour lists
   (walls first), as the full pass did: the tests, the contacts found and the logged values
   are those of the full pass. */

namespace {

// Give entry e the class cls (-1: candidate, 0: apart, 1: touching): it enters the candidates
// as `made` (with its state of the previous step) or leaves them; a new contact (touching now,
// not at the previous step) is added to `found` when `record`.
template <class Entry, class Cand>
void set_class(std::vector<Entry> &entries, std::vector<Cand> &cands, int e, int cls, Cand made,
               bool record, std::vector<int> &found) {
  Entry &entry = entries[e];
  int before = entry.state;
  if (entry.cand >= 0) {
    if (cls < 0) return;
    before = cands[entry.cand].touching;
    cands[entry.cand] = cands.back();
    entries[cands[entry.cand].entry].cand = entry.cand;
    cands.pop_back();
    entry.cand = -1;
  }
  if (cls < 0) {
    entry.cand = (int)cands.size();
    made.touching = before;
    cands.push_back(made);
    return;
  }
  entry.state = cls;
  if (cls && !before && record) found.push_back(e);
}

}  // namespace

void FixRoughCharge::classify_pair(int e) {
  const PairEntry &p = pairs_[e];
  const double *xa = &x0_[3 * (size_t)p.a], *xb = &x0_[3 * (size_t)p.b];
  const double dx = xa[0] - xb[0], dy = xa[1] - xb[1], dz = xa[2] - xb[2];
  const double rsq = dx * dx + dy * dy + dz * dz, radsum = r0_[p.a] + r0_[p.b];
  const double hi = radsum + margin_used_, lo = radsum - margin_used_;
  // branch-free: -1 (candidate) + 1 if apart + 2 if touching
  const int cls = -1 + (rsq >= hi * hi) + 2 * ((lo > 0) & (rsq < lo * lo));
  const PairCand made = {p.a, p.b, radsum, e, 0};
  set_class(pairs_, pair_cands_, e, cls, made, record_, new_pairs_);
}

void FixRoughCharge::classify_wall(int e) {
  const WallEntry &w = wall_entries_[e];
  double delta[3];
  const double dn = walls_[w.wall]->resolveContact(&x0_[3 * (size_t)w.i], r0_[w.i], delta);
  const double h = 0.5 * margin_used_;
  const int cls = -1 + (dn >= h) + 2 * (dn < -h);
  const WallCand made = {w.i, w.wall, e, 0};
  set_class(wall_entries_, wall_cands_, e, cls, made, record_, new_walls_);
}

void FixRoughCharge::refresh(int i) {
  double **x = atom->x;
  x0_[3 * (size_t)i] = x[i][0];
  x0_[3 * (size_t)i + 1] = x[i][1];
  x0_[3 * (size_t)i + 2] = x[i][2];
}

void FixRoughCharge::build_all() {
  double *radius = atom->radius;
  int *tag = atom->tag, *mask = atom->mask;
  const int nlocal = atom->nlocal, nall = nlocal + atom->nghost;
  n_builds_ += 1;

  // the states of the previous step, by tag
  int max_tag = 0;
  for (int i = 0; i < nall; ++i) max_tag = tag[i] > max_tag ? tag[i] : max_tag;
  for (size_t e = 0; e < wall_entries_.size(); ++e)
    max_tag = wall_entries_[e].tag > max_tag ? wall_entries_[e].tag : max_tag;
  wall_by_tag_.assign((size_t)max_tag + 1, 0u);
  for (size_t e = 0; e < wall_entries_.size(); ++e) {
    const WallEntry &w = wall_entries_[e];
    if (w.cand >= 0 ? wall_cands_[w.cand].touching : w.state)
      wall_by_tag_[w.tag] |= 1u << w.wall;
  }
  // touching pairs: a chain of the partners' tags per tag_a
  for (size_t e = 0; e < pairs_.size(); ++e)
    max_tag = pairs_[e].tag_a > max_tag ? pairs_[e].tag_a : max_tag;
  touch_head_.assign((size_t)max_tag + 1, -1);
  touch_next_.clear();
  touch_partner_.clear();
  for (size_t e = 0; e < pairs_.size(); ++e) {
    const PairEntry &p = pairs_[e];
    if (!(p.cand >= 0 ? pair_cands_[p.cand].touching : p.state)) continue;
    touch_next_.push_back(touch_head_[p.tag_a]);
    touch_partner_.push_back(p.tag_b);
    touch_head_[p.tag_a] = (int)touch_partner_.size() - 1;
  }

  if (nall > 0 && atom->x[nall - 1] != atom->x[0] + 3 * (nall - 1))
    error->one(FLERR, "fix roughcharge: atom->x is not one contiguous block");
  x0_.resize(3 * (size_t)nall);
  r0_.resize((size_t)nall);
  for (int i = 0; i < nall; ++i) {
    refresh(i);
    r0_[i] = radius[i];
  }

  // the entries, in the order of the neighbour lists, with their states of the previous step
  wall_entries_.clear();
  for (int w = 0; w < (int)walls_.size(); ++w) {
    // the wall's own neighbour list (atoms within radius + skin, rebuilt by its fix
    // wall/gran in pre_force whenever LIGGGHTS re-neighbours)
    int *near = NULL;
    const int n_near = walls_[w]->getNeighbors(near);
    for (int k = 0; k < n_near; ++k) {
      const int i = near[k];
      if (i >= nlocal || !(mask[i] & groupbit)) continue;
      const WallEntry c = {i, tag[i], w, -1, (int)(wall_by_tag_[tag[i]] >> w & 1u)};
      wall_entries_.push_back(c);
    }
  }
  pairs_.clear();
  NeighList *list = force->pair->list;
  // Periodic images: in a serial run the partner j of a pair that touches across a periodic
  // boundary is a ghost (j >= nlocal, the image of a local atom). With newton off (in.box;
  // pair gran with tangential history requires it) the half list holds such a pair both
  // ways, local i with the image of j and local j with the image of i, so each physical pair
  // is taken once: from the entry whose local atom has the lower tag. With newton on the
  // half list already holds it once (LAMMPS keeps a local-ghost pair on one side by
  // coordinates; taking it from the lower tag's side instead would drop the pairs kept on
  // the higher tag's side), so every entry is kept. A ghost that is the image of the local
  // atom itself (equal tags) is no contact. The pair's positions are the entry's (a ghost's
  // are its image's); its charges, radii and velocities are the local owners' (found by tag
  // through atom->map, see owner()). Without ghosts (fixed boundaries, one rank) every entry
  // is kept as before: the same entries, order and log.
  const bool both_ways = force->newton_pair == 0;
  if (list != NULL) {
    for (int ii = 0; ii < list->inum; ++ii) {
      const int i = list->ilist[ii];
      if (!(mask[i] & groupbit)) continue;
      const int *jlist = list->firstneigh[i];
      for (int jj = 0; jj < list->numneigh[i]; ++jj) {
        const int j = jlist[jj] & NEIGHMASK;
        if (!(mask[j] & groupbit)) continue;
        if (j >= nlocal || i >= nlocal) {
          if (tag[i] == tag[j] || (both_ways && tag[i] > tag[j])) continue;
          if (atom->map_style == 0)
            error->one(FLERR, "fix roughcharge: periodic images need atom_modify map array");
        }
        const int a = tag[i] < tag[j] ? i : j, b = tag[i] < tag[j] ? j : i;
        int before = 0;
        for (int t = touch_head_[tag[a]]; t >= 0 && !before; t = touch_next_[t])
          before = touch_partner_[t] == tag[b];
        const PairEntry p = {a, b, tag[a], tag[b], -1, before};
        pairs_.push_back(p);
      }
    }
  }

  // each atom's entries (CSR)
  pair_start_.assign((size_t)nall + 1, 0);
  for (size_t e = 0; e < pairs_.size(); ++e) {
    pair_start_[pairs_[e].a + 1] += 1;
    pair_start_[pairs_[e].b + 1] += 1;
  }
  for (int i = 0; i < nall; ++i) pair_start_[i + 1] += pair_start_[i];
  pair_of_.resize(2 * pairs_.size());
  moved_.assign(pair_start_.begin(), pair_start_.end() - 1);  // fill positions
  for (size_t e = 0; e < pairs_.size(); ++e) {
    pair_of_[moved_[pairs_[e].a]++] = (int)e;
    pair_of_[moved_[pairs_[e].b]++] = (int)e;
  }
  wall_start_.assign((size_t)nall + 1, 0);
  for (size_t e = 0; e < wall_entries_.size(); ++e) wall_start_[wall_entries_[e].i + 1] += 1;
  for (int i = 0; i < nall; ++i) wall_start_[i + 1] += wall_start_[i];
  wall_of_.resize(wall_entries_.size());
  moved_.assign(wall_start_.begin(), wall_start_.end() - 1);
  for (size_t e = 0; e < wall_entries_.size(); ++e)
    wall_of_[moved_[wall_entries_[e].i]++] = (int)e;

  pair_cands_.clear();
  wall_cands_.clear();
  for (size_t e = 0; e < wall_entries_.size(); ++e) classify_wall((int)e);
  for (size_t e = 0; e < pairs_.size(); ++e) classify_pair((int)e);

  built_ncalls_ = neighbor->ncalls;
  built_nlocal_ = nlocal;
  built_nall_ = nall;
  built_ = true;
}

void FixRoughCharge::detect(bool charge) {
  double **x = atom->x, **v = atom->v, *radius = atom->radius;
  const int nlocal = atom->nlocal, nall = nlocal + atom->nghost;
  record_ = charge;
  bool rebuild = !built_ || neighbor->ncalls != built_ncalls_ || nlocal != built_nlocal_ ||
                 nall != built_nall_;
  int n_moved = 0;  // atoms moved by M/2 from their reference: moved_[0, n_moved)
  if (!rebuild) {
    const double h = 0.5 * margin_used_ * (1.0 - 1e-6), hsq = h * h;
    // atom->x is one block of 3 nmax doubles (checked in build_all)
    const double *x0 = x0_.data(), *xs = nall > 0 ? x[0] : NULL;
    if (moved_.size() < (size_t)nall) moved_.resize((size_t)nall);
    int *moved = moved_.data();
    for (int i = 0; i < nall; ++i) {  // branch-free, as the candidates' tests below
      const double dx = xs[3 * i] - x0[3 * i], dy = xs[3 * i + 1] - x0[3 * i + 1],
                   dz = xs[3 * i + 2] - x0[3 * i + 2];
      moved[n_moved] = i;
      n_moved += dx * dx + dy * dy + dz * dz >= hsq;
    }
    // any change of a radius (bitwise) rebuilds
    rebuild = nall > 0 && std::memcmp(radius, r0_.data(), (size_t)nall * sizeof(double)) != 0;
  }
  if (rebuild) {
    build_all();
  } else if (n_moved > 0) {
    n_refresh_ += n_moved;
    const int *moved = moved_.data();
    for (int k = 0; k < n_moved; ++k) refresh(moved[k]);
    for (int k = 0; k < n_moved; ++k) {
      const int i = moved[k];
      for (int m = pair_start_[i]; m < pair_start_[i + 1]; ++m) classify_pair(pair_of_[m]);
      for (int m = wall_start_[i]; m < wall_start_[i + 1]; ++m) classify_wall(wall_of_[m]);
    }
  }

  // the candidates' overlap tests, branch-free (the entries of new contacts are written to
  // found_ and kept by advancing its count)
  const int record = charge ? 1 : 0;
  const size_t nw = wall_cands_.size(), np = pair_cands_.size();
  if (found_.size() < std::max(nw, np)) found_.resize(std::max(nw, np));
  int *found = found_.data();
  size_t n_found = 0;
  WallCand *wc = wall_cands_.data();
  for (size_t k = 0; k < nw; ++k) {
    double delta[3] = {0.0, 0.0, 0.0};
    const int now = walls_[wc[k].wall]->resolveContact(x[wc[k].i], radius[wc[k].i], delta) < 0;
    found[n_found] = wc[k].entry;
    n_found += now & (wc[k].touching ^ 1) & record;
    wc[k].touching = now;
  }
  new_walls_.insert(new_walls_.end(), found, found + n_found);
  n_found = 0;
  const double *xs = np ? x[0] : NULL;
  PairCand *pc = pair_cands_.data();
  for (size_t k = 0; k < np; ++k) {
    const double *xa = xs + 3 * pc[k].a, *xb = xs + 3 * pc[k].b;
    const double dx = xa[0] - xb[0], dy = xa[1] - xb[1], dz = xa[2] - xb[2];
    const double radsum = pc[k].radsum;  // r_a + r_b: radii are constant between builds
    const int now = dx * dx + dy * dy + dz * dz < radsum * radsum;
    found[n_found] = pc[k].entry;
    n_found += now & (pc[k].touching ^ 1) & record;
    pc[k].touching = now;
  }
  new_pairs_.insert(new_pairs_.end(), found, found + n_found);

  // charge in the order of the neighbour lists: walls (in the fix's order) first
  std::sort(new_walls_.begin(), new_walls_.end());
  for (size_t k = 0; k < new_walls_.size(); ++k) {
    const WallEntry &c = wall_entries_[new_walls_[k]];
    const int i = c.i;
    double delta[3] = {0.0, 0.0, 0.0};
    walls_[c.wall]->resolveContact(x[i], radius[i], delta);
    // delta points from the centre to the wall: u_n = v . delta/|delta|
    const double d = std::sqrt(delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]);
    const double un = (v[i][0] * delta[0] + v[i][1] * delta[1] + v[i][2] * delta[2]) / d;
    charge_wall(i, c.wall, un);
  }
  new_walls_.clear();
  std::sort(new_pairs_.begin(), new_pairs_.end());
  for (size_t k = 0; k < new_pairs_.size(); ++k) {
    const int a = pairs_[new_pairs_[k]].a, b = pairs_[new_pairs_[k]].b;
    // approach speed along the line of centres (the entry's positions: a ghost's are its
    // image's), a towards b, with the owners' velocities
    const int oa = owner(a), ob = owner(b);
    const double dx = x[a][0] - x[b][0], dy = x[a][1] - x[b][1], dz = x[a][2] - x[b][2];
    const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
    const double sx = x[b][0] - x[a][0], sy = x[b][1] - x[a][1], sz = x[b][2] - x[a][2];
    const double un =
        ((v[oa][0] - v[ob][0]) * sx + (v[oa][1] - v[ob][1]) * sy + (v[oa][2] - v[ob][2]) * sz) /
        r;
    charge_pair(oa, ob, un);
  }
  new_pairs_.clear();
}

int FixRoughCharge::owner(int i) {
  if (i < atom->nlocal) return i;
  const int o = atom->map(atom->tag[i]);
  if (o < 0 || o >= atom->nlocal)
    error->one(FLERR, "fix roughcharge: a ghost atom without a local owner (one MPI rank only)");
  return o;
}

void FixRoughCharge::charge_wall(int i, int wall, double un) {
  if (!(un > 0)) {
    n_skipped_ += 1;
    return;
  }
  double *q = property_->vector_atom;
  double r = atom->radius[i], qb = q[i], dq, area, qa;
  if (rc_table_charge(table_, 1, &un, &r, &qb, &dq, &area, &qa) != 0)
    error->one(FLERR, rc_table_error(table_));
  q[i] = qa;
  wall_charge_ -= dq;
  n_wall_ += 1;
  if (log_)
    fprintf(log_, "W " BIGINT_FORMAT " %d %d %.17g %.17g %.17g %.17g %.17g %.17g\n",
            update->ntimestep, atom->tag[i], wall, un, r, qb, dq, area, qa);
}

void FixRoughCharge::charge_pair(int a, int b, double un) {
  if (!(un > 0)) {
    n_skipped_ += 1;
    return;
  }
  double *q = property_->vector_atom;
  const double qa = q[a], qb = q[b];
  if (pair_table_ != NULL) {
    double ra = atom->radius[a], rb = atom->radius[b], dq_a, dq_b, area, qa_after, qb_after;
    if (rc_table_charge_pp(pair_table_, 1, &un, &ra, &rb, &qa, &qb, &dq_a, &dq_b, &area,
                           &qa_after, &qb_after) != 0)
      error->one(FLERR, rc_table_error(pair_table_));
    q[a] = qa_after;
    q[b] = qb_after;
    log_pair(a, b, un, qa, qb, dq_a, dq_b);
    return;
  }
  // Without a particle-particle table: particles of one material exchange no charge.
  const double dq_a = 0.0, dq_b = -dq_a;
  q[a] = qa + dq_a;
  q[b] = qb + dq_b;
  log_pair(a, b, un, qa, qb, dq_a, dq_b);
}

void FixRoughCharge::log_pair(int a, int b, double un, double qa, double qb, double dq_a,
                              double dq_b) {
  n_pair_ += 1;
  if (log_)
    fprintf(log_, "P " BIGINT_FORMAT " %d %d %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n",
            update->ntimestep, atom->tag[a], atom->tag[b], un, atom->radius[a], atom->radius[b],
            qa, qb, dq_a, dq_b);
}

double FixRoughCharge::compute_vector(int k) {
  if (k == 0) return n_wall_;
  if (k == 1) return n_pair_;
  if (k == 3) return wall_charge_;
  if (k == 4) return n_skipped_;
  if (k == 5) return n_builds_;
  if (k == 6) return n_refresh_;
  if (k == 7) return time_s_;
  double local = 0, total = 0;
  const double *q = property_ ? property_->vector_atom : NULL;
  for (int i = 0; q && i < atom->nlocal; ++i)
    if (atom->mask[i] & groupbit) local += q[i];
  MPI_Allreduce(&local, &total, 1, MPI_DOUBLE, MPI_SUM, world);
  return total;
}
