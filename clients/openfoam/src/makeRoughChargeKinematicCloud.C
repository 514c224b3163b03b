/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: register the roughCharge cloud function
    object for basicKinematicCloud (clouds without pair collisions).
\*---------------------------------------------------------------------------*/

#include "basicKinematicCloud.H"
#include "RoughCharge.H"

makeCloudFunctionObjectType(RoughCharge, basicKinematicCloud);

// ************************************************************************* //
