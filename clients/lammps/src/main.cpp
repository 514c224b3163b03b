/* lmp-roughcharge: Debian's LAMMPS (liblammps, 29 Sep 2021) with `fix roughcharge` added.

   Debian 12 builds LAMMPS without its PLUGIN package (`lmp -h` lists no PLUGIN; the
   `plugin` command is unknown), so a fix cannot be loaded into the stock `lmp`. This
   driver is LAMMPS' own main() plus one line: it inserts the roughcharge fix into Modify's
   public style map (Modify::fix_map) before the input is read. Nothing of the library is
   modified or re-implemented; every other command is the stock library's.

   Usage: exactly as lmp:  lmp-roughcharge -in in.case [-var NAME VALUE ...]
*/
#include "fix_roughcharge.h"
#include "input.h"
#include "lammps.h"
#include "modify.h"

#include <mpi.h>
#include <string>

using namespace LAMMPS_NS;

namespace {

Fix *create_roughcharge(LAMMPS *lmp, int narg, char **arg) {
  return new FixRoughCharge(lmp, narg, arg);
}

}  // namespace

int main(int argc, char **argv) {
  MPI_Init(&argc, &argv);
  LAMMPS *lmp = new LAMMPS(argc, argv, MPI_COMM_WORLD);
  (*lmp->modify->fix_map)["roughcharge"] = &create_roughcharge;
  lmp->input->file();
  delete lmp;
  MPI_Finalize();
  return 0;
}
