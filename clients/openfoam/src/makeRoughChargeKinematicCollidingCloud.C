/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: register the roughCharge cloud function
    object for basicKinematicCollidingCloud (icoUncoupledKinematicParcelFoam,
    DPMFoam, ...). Loaded with libs ("libroughChargeFunctionObject.so").
\*---------------------------------------------------------------------------*/

#include "basicKinematicCollidingCloud.H"
#include "RoughCharge.H"

makeCloudFunctionObjectType(RoughCharge, basicKinematicCollidingCloud);

// ************************************************************************* //
