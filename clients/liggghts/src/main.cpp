/* liggghts-roughcharge: Debian's LIGGGHTS 3.8 (libliggghts) with `fix roughcharge` added.

   LIGGGHTS registers fix styles at compile time (style_fix.h in modify.cpp), and the
   packaged library cannot be recompiled cheaply. This driver is LIGGGHTS' own main()
   plus one line: it inserts the roughcharge fix into Modify's style map before the input
   is read. The map is a private member, reached through an explicit template
   instantiation (where C++ waives access checks, [temp.explicit]); nothing of the library
   is modified or re-implemented.

   Usage: exactly as liggghts:  liggghts-roughcharge -in in.case [-echo screen ...]
*/
#include "fix_roughcharge.h"
#include "input.h"
#include "lammps.h"
#include "modify.h"

#include <map>
#include <mpi.h>
#include <string>

using namespace LAMMPS_NS;

namespace {

typedef Fix *(*FixCreator)(LAMMPS *, int, char **);
typedef std::map<std::string, FixCreator> *Modify::*FixMapMember;

FixMapMember fix_map_member();

template <FixMapMember M> struct FixMapAccess {
  friend FixMapMember fix_map_member() { return M; }
};
template struct FixMapAccess<&Modify::fix_map>;

Fix *create_roughcharge(LAMMPS *lmp, int narg, char **arg) {
  return new FixRoughCharge(lmp, narg, arg);
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  LAMMPS *lmp = new LAMMPS(argc, argv, MPI_COMM_WORLD);
  (lmp->modify->*fix_map_member())->insert(std::make_pair(std::string("roughcharge"),
                                                          &create_roughcharge));
  lmp->input->file();
  delete lmp;
  MPI_Finalize();
  return 0;
}
