/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: triboelectric charging of parcels at walls

Class
    Foam::RoughCharge

Group
    grpLagrangianIntermediateFunctionObjects

Description
    Cloud function object that charges parcels when they hit selected wall
    patches, with the rough-particle charging model of Jantac et al.
    (Advanced Powder Technology; roughcharge PHYSICS.md) served by a
    roughcharge lookup table:

        dq = sigma_q A_r(r, u_n) (1 - q/q_inf(r, u_n))

    with r the parcel radius (m), u_n the normal impact velocity (m/s),
    A_r the ensemble-mean real contact area (m^2), q_inf the saturation
    charge (C) and sigma_q the pair's charge density (C/m^2) (condenser model,
    Matsusaka et al. 2010).

    Structure as ParticleErosion:
      - postPatch (called *before* the patch interaction model, so the
        velocity is the incoming one) records each impact on the selected
        patches: parcel identity (origProc, origId), normal impact velocity,
        diameter, patch and face;
      - postEvolve (once per time step) charges all impacts of the step:
          mode service: one binary RCQ1 batch POSTed to
                        serviceUrl/v1/tables/<table>/charge (libcurl);
          mode table:   local interpolation of the table's OpenFOAM export
                        (no network), identical numbers;
        a parcel that hits several times within one step is charged in
        successive rounds (round k holds the k-th impacts), so the rule is
        applied sequentially;
      - keeps the charge of every parcel (HashTable keyed by
        (origProc, origId)), writes per-step statistics and every impact
        record to postProcessing, and accumulates the per-wall-face charge
        field <cloud>Qcharge (C): the charge left on each wall face,
        -sum(nParticle dq) (charge conservation).

Usage
    In constant/<cloud>Properties, with libs ("libroughChargeFunctionObject.so")
    in system/controlDict:
    \verbatim
    cloudFunctions
    {
        roughCharge1
        {
            type        roughCharge;
            patches     (walls);              // wordRes
            mode        service;              // service | table
            serviceUrl  "http://127.0.0.1:8000";
            table       "<id>";               // service: table id or spec JSON file
                                              // table:   directory of the export
            timeout     10;                   // s, per HTTP request
            buildTimeout 600;                 // s, waiting for a table build
            sampling    mean;                 // mean | sample (service only)
            seed        0;                    // sample mode: seed + time index
            writeImpacts true;                // impacts.dat with every impact
        }
    }
    \endverbatim

    Output (postProcessing/lagrangian/<cloud>/<name>/<startTime>/):
      charge.dat   time nImpacts nImpactsTotal nRequests nParcels nCharged
                   totalCharge_C meanCharge_C wallCharge_C
      impacts.dat  time origProc origId patch face u_n_m_s d_m nParticle
                   q_before_C dq_C area_m2 q_after_C

SourceFiles
    RoughCharge.C

\*---------------------------------------------------------------------------*/

#ifndef RoughCharge_H
#define RoughCharge_H

#include "CloudFunctionObject.H"
#include "DynamicList.H"
#include "HashTable.H"
#include "OFstream.H"
#include "labelPair.H"
#include "volFields.H"

#include "roughChargeClient.H"
#include "roughChargeTable.H"

#include <memory>

namespace Foam
{

/*---------------------------------------------------------------------------*\
                        Class RoughCharge Declaration
\*---------------------------------------------------------------------------*/

template<class CloudType>
class RoughCharge
:
    public CloudFunctionObject<CloudType>
{
    // Private Data

        typedef typename CloudType::parcelType parcelType;

        typedef HashTable<scalar, labelPair, Hash<labelPair>> chargeTable;

        //- One recorded impact
        struct impact
        {
            label origProc;
            label origId;
            label patchi;
            label facei;
            scalar un;
            scalar d;
            scalar nParticle;
        };

        //- Patches to charge on
        labelList patchIDs_;

        //- true: HTTP service; false: local table
        bool serviceMode_;

        //- Service base URL
        std::string serviceUrl_;

        //- Table id (service) or directory (table)
        std::string tableId_;

        //- Per-request timeout (s)
        scalar timeout_;

        //- Time allowed for a table build (s)
        scalar buildTimeout_;

        //- 0 mean, 1 sample
        uint32_t sampling_;

        //- Base seed of sample mode
        uint64_t seed_;

        //- Write every impact record
        bool writeImpacts_;

        //- Service connection (service mode)
        std::unique_ptr<roughCharge::Client> client_;

        //- Local table (table mode)
        std::unique_ptr<roughCharge::Table> table_;

        //- Charge per parcel (C), keyed by (origProc, origId)
        chargeTable charge_;

        //- Impacts of the current time step
        DynamicList<impact> impacts_;

        //- Wall charge field (C per face)
        autoPtr<volScalarField> QPtr_;

        //- Output files (master / per processor)
        autoPtr<OFstream> statsFile_;
        autoPtr<OFstream> impactsFile_;

        //- Totals
        label nImpactsTotal_;
        label nBatches_;
        scalar wallCharge_;
        scalar chargingSeconds_;


    // Private Member Functions

        //- Local patch index or -1
        label applyToPatch(const label globalPatchi) const;

        //- Connect / load the table (first use)
        void initialise();

        //- Open the output files
        void makeFiles();

        //- Charge the current impacts
        void chargeImpacts();


protected:

        //- Write the Qcharge field
        virtual void write();


public:

    //- Runtime type information
    TypeName("roughCharge");


    // Constructors

        RoughCharge
        (
            const dictionary& dict,
            CloudType& owner,
            const word& modelName
        );

        RoughCharge(const RoughCharge<CloudType>& rc);

        virtual autoPtr<CloudFunctionObject<CloudType>> clone() const
        {
            return autoPtr<CloudFunctionObject<CloudType>>
            (
                new RoughCharge<CloudType>(*this)
            );
        }


    //- Destructor
    virtual ~RoughCharge();


    // Member Functions

        //- Charge of a parcel (C), 0 if it never hit a charging wall
        scalar parcelCharge(const parcelType& p) const;

        //- Post-patch hook: record an impact (before the patch interaction)
        virtual void postPatch
        (
            const parcelType& p,
            const polyPatch& pp,
            bool& keepParticle
        );

        //- Post-evolve hook: charge the step's impacts, write statistics
        virtual void postEvolve();
};


} // End namespace Foam

#ifdef NoRepository
    #include "RoughCharge.C"
#endif

#endif

// ************************************************************************* //
