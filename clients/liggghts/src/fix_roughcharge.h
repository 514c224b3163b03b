/* ----------------------------------------------------------------------
   roughcharge LIGGGHTS client: triboelectric charging at impacts.

   fix ID group roughcharge table FILE.rctable property NAME wall WFIX [WFIX ...] &
       [pair PP.rctable|none] [log FILE|none] [margin M]

   Each time step (post_force: positions of the new step, forces computed but
   velocities not yet changed by them, i.e. the half-step velocity before the
   new contact's force acts) the fix finds the contacts that are new since the
   previous step:
     - particle-wall: overlap with the primitive wall of each listed
       fix wall/gran (LIGGGHTS' own PrimitiveWall::resolveContact, over the
       wall's neighbour list);
     - particle-particle: overlap of a pair in the granular pair style's
       neighbour list;
   only the pairs within M of contact (atom-wall entries: within M/2) at
   per-atom reference positions are tested each step, which finds exactly the
   contacts of a test of every neighbour-list entry (see "Finding the new
   contacts" in the .cpp); margin M (m, default a quarter of the neighbour
   skin; 0: test every entry each step) trades fewer tests for more
   re-classification;
   takes the pre-contact normal velocity u_n (approach speed, m/s) and charges
   through the roughcharge C evaluator (clients/c, the same numbers as
   roughcharge.core.interpolation.charge_collisions):
       dq = sigma_q A_r(r, u_n) (1 - q/q_inf(r, u_n))   (docs/model.md section 6)
   The particle's charge (C) is the per-atom value of the fix property/atom
   whose variable name is NAME (scalar; dump it as f_<its fix ID>); the wall
   keeps -dq (charge conservation).
   Particle-particle contacts: with `pair PP.rctable` (a particle-particle
   table, collision kind 1, e.g. the beads' material against itself) through
   rc_table_charge_pp, the same numbers as
   roughcharge.core.interpolation.charge_pair_collisions (mean mode):
       dq_a = A_r(r_a, r_b, u_n) [sigma_ab - (q_a/4 pi r_a^2 - q_b/4 pi r_b^2)],
       dq_b = -dq_a   (pp-condenser law, docs/model.md section 9)
   with a the lower tag; without `pair`, the particles are taken to be of one
   uncharged-equal material and exchange no charge (dq = 0 for both; counted and
   logged). Impacts with u_n <= 0 are not charged (counted).
   Periodic boundaries: a pair touching across one is charged once (with newton
   off the neighbour list holds it twice, each local atom with the other's
   periodic image: the entry of the lower tag's local atom is kept), its charge
   going to the two local atoms.

   Global vector (thermo f_ID[k]): 1 wall impacts charged, 2 particle-particle
   contacts, 3 total particle charge (C), 4 wall charge (C), 5 contacts not
   charged (u_n <= 0), 6 builds of the contact candidates (at each re-neighbouring),
   7 atoms re-classified (moved by M/2 from their reference position), 8 wall-clock
   time spent in the fix's post_force (s: finding and charging the new contacts).
   log FILE (or none): one line per new contact:
     W step tag wall u_n_m_s radius_m q_before_C dq_C area_m2 q_after_C
     P step tag_a tag_b u_n_m_s radius_a_m radius_b_m q_a_C q_b_C dq_a_C dq_b_C
   Serial runs only (one MPI rank). Units: SI (LIGGGHTS units si).
------------------------------------------------------------------------- */

#ifdef FIX_CLASS

FixStyle(roughcharge,FixRoughCharge)

#else

#ifndef LMP_FIX_ROUGHCHARGE_H
#define LMP_FIX_ROUGHCHARGE_H

#include "fix.h"

#include <cstdio>
#include <stdint.h>
#include <string>
#include <vector>

struct rc_table;

namespace LAMMPS_NS {

class FixRoughCharge : public Fix {
 public:
  FixRoughCharge(class LAMMPS *, int, char **);
  ~FixRoughCharge();
  int setmask();
  void init();
  void setup(int);
  void post_force(int);
  double compute_vector(int);

 private:
  void detect(bool charge);
  void build_all();
  void refresh(int i);
  void classify_pair(int e);
  void classify_wall(int e);
  void charge_wall(int i, int wall, double un);
  int owner(int i);
  void charge_pair(int a, int b, double un);
  void log_pair(int a, int b, double un, double qa, double qb, double dq_a, double dq_b);

  rc_table *table_, *pair_table_;
  std::string table_path_, pair_path_, property_name_;
  std::vector<std::string> wall_ids_;
  std::vector<class PrimitiveWall *> walls_;
  class Fix *property_;
  FILE *log_;

  // Contact candidates (see detect() in the .cpp). Entries: the pairs of the pair style's
  // neighbour list (each physical pair once: see build_all) and the atoms of each wall's
  // neighbour list, in the order of those lists (a = the lower tag; a or b may be a ghost, the
  // periodic image of a local atom); cand: the entry's place in pair_cands_ / wall_cands_, or
  // -1 while it provably touches or is apart (state: 1 or 0). A candidate holds its atoms, its
  // entry and its contact state at the last step it was tested.
  struct PairEntry {
    int a, b, tag_a, tag_b, cand, state;
  };
  struct WallEntry {
    int i, tag, wall, cand, state;
  };
  struct PairCand {
    int a, b;
    double radsum;
    int entry, touching;
  };
  struct WallCand {
    int i, wall, entry, touching;
  };
  std::vector<PairEntry> pairs_;
  std::vector<WallEntry> wall_entries_;
  std::vector<PairCand> pair_cands_;
  std::vector<WallCand> wall_cands_;
  // per local atom: its pair and wall entries (CSR: atom i owns [start[i], start[i + 1]))
  std::vector<int> pair_start_, pair_of_, wall_start_, wall_of_;
  // reference position and radius of each atom (set when its entries were last classified),
  // and the neighbour build and atom counts the entries were built for
  std::vector<double> x0_, r0_;
  bigint built_ncalls_;
  int built_nlocal_, built_nall_;
  bool built_, record_;
  double margin_;       // keyword margin (m); < 0: not given (a quarter of the skin)
  double margin_used_;  // m
  // scratch
  std::vector<int> moved_, new_pairs_, new_walls_, found_;
  std::vector<uint32_t> wall_by_tag_;
  std::vector<int> touch_head_, touch_next_, touch_partner_;

  double n_wall_, n_pair_, n_skipped_, wall_charge_, n_refresh_, n_builds_, time_s_;
};

}

#endif
#endif
