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
#include "pair.h"
#include "primitive_wall.h"
#include "update.h"

#include "roughcharge_table.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <mpi.h>

using namespace LAMMPS_NS;
using namespace FixConst;

FixRoughCharge::FixRoughCharge(LAMMPS *lmp, int narg, char **arg)
    : Fix(lmp, narg, arg), table_(NULL), pair_table_(NULL), property_(NULL), log_(NULL), n_wall_(0), n_pair_(0),
      n_skipped_(0), wall_charge_(0) {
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
    } else if (strcmp(arg[k], "wall") == 0 && k + 1 < narg) {
      while (k + 1 < narg && strcmp(arg[k + 1], "table") && strcmp(arg[k + 1], "property") &&
             strcmp(arg[k + 1], "log") && strcmp(arg[k + 1], "pair"))
        wall_ids_.push_back(arg[++k]);
    } else {
      error->fix_error(FLERR, this,
                       "expected: table FILE property NAME wall WFIX... [pair FILE] [log FILE]");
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
  size_vector = 5;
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
}

void FixRoughCharge::setup(int) { detect(false); }

void FixRoughCharge::post_force(int) { detect(true); }

void FixRoughCharge::grow(int max_tag) {
  const size_t need = (size_t)max_tag + 1;
  if (wall_prev_.size() >= need) return;
  wall_prev_.resize(need, 0);
  wall_now_.resize(need, 0);
  pair_prev_.resize(need);
  pair_now_.resize(need);
}

void FixRoughCharge::detect(bool charge) {
  double **x = atom->x, **v = atom->v, *radius = atom->radius;
  int *tag = atom->tag, *mask = atom->mask;
  const int nlocal = atom->nlocal, nall = nlocal + atom->nghost;
  int max_tag = 0;
  for (int i = 0; i < nall; ++i) max_tag = tag[i] > max_tag ? tag[i] : max_tag;
  grow(max_tag);

  const int nwalls = (int)walls_.size();
  std::fill(wall_now_.begin(), wall_now_.end(), 0u);
  for (int w = 0; w < nwalls; ++w) {
    // the wall's own neighbour list (atoms within radius + skin, rebuilt by its fix
    // wall/gran in pre_force whenever LIGGGHTS re-neighbours)
    int *near = NULL;
    const int n_near = walls_[w]->getNeighbors(near);
    for (int k = 0; k < n_near; ++k) {
      const int i = near[k];
      if (i >= nlocal || !(mask[i] & groupbit)) continue;
      double delta[3];
      const double dn = walls_[w]->resolveContact(x[i], radius[i], delta);
      if (!(dn < 0)) continue;
      const int ti = tag[i];
      wall_now_[ti] |= 1u << w;
      if (!charge || (wall_prev_[ti] >> w & 1u)) continue;
      // delta points from the centre to the wall: u_n = v . delta/|delta|
      const double d = std::sqrt(delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2]);
      const double un = (v[i][0] * delta[0] + v[i][1] * delta[1] + v[i][2] * delta[2]) / d;
      charge_wall(i, w, un);
    }
  }
  wall_prev_.swap(wall_now_);

  for (size_t t = 0; t < pair_now_.size(); ++t) pair_now_[t].clear();
  NeighList *list = force->pair->list;
  if (list != NULL) {
    for (int ii = 0; ii < list->inum; ++ii) {
      const int i = list->ilist[ii];
      if (!(mask[i] & groupbit)) continue;
      const int *jlist = list->firstneigh[i];
      for (int jj = 0; jj < list->numneigh[i]; ++jj) {
        const int j = jlist[jj] & NEIGHMASK;
        if (!(mask[j] & groupbit)) continue;
        const double dx = x[i][0] - x[j][0], dy = x[i][1] - x[j][1], dz = x[i][2] - x[j][2];
        const double rsq = dx * dx + dy * dy + dz * dz, radsum = radius[i] + radius[j];
        if (!(rsq < radsum * radsum)) continue;
        const int a = tag[i] < tag[j] ? i : j, b = tag[i] < tag[j] ? j : i;
        pair_now_[tag[a]].push_back(tag[b]);
        if (!charge) continue;
        const std::vector<int> &before = pair_prev_[tag[a]];
        bool known = false;
        for (size_t k = 0; k < before.size() && !known; ++k) known = before[k] == tag[b];
        if (known) continue;
        // approach speed along the line of centres, a towards b
        const double r = std::sqrt(rsq);
        const double sx = x[b][0] - x[a][0], sy = x[b][1] - x[a][1], sz = x[b][2] - x[a][2];
        const double un = ((v[a][0] - v[b][0]) * sx + (v[a][1] - v[b][1]) * sy +
                           (v[a][2] - v[b][2]) * sz) / r;
        charge_pair(a, b, un);
      }
    }
  }
  pair_prev_.swap(pair_now_);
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
  double local = 0, total = 0;
  const double *q = property_ ? property_->vector_atom : NULL;
  for (int i = 0; q && i < atom->nlocal; ++i)
    if (atom->mask[i] & groupbit) local += q[i];
  MPI_Allreduce(&local, &total, 1, MPI_DOUBLE, MPI_SUM, world);
  return total;
}
