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
        applied sequentially; with `asynchronous true;` (default) the step's
        request runs on a worker thread while the solver computes the next
        step, and is collected before that step's impacts are charged (so
        every impact still sees its parcel's up-to-date charge); at write
        times and at the last step the request is waited for at once;
      - keeps the charge of every parcel (hash table keyed by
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
            asynchronous true;                // overlap requests with the next step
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
#include "HashTable.H"
#include "OFstream.H"
#include "labelPair.H"
#include "volFields.H"

#include "roughChargeClient.H"
#include "roughChargeTable.H"

#include <future>
#include <unordered_map>
#include <memory>
#include <vector>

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

        //- Parcel charges keyed by (origProc << 32 | origId): an identity
        //  hash keeps the per-step statistics loop over all parcels cheap
        typedef std::unordered_map<uint64_t, double> chargeTable;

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

        //- The impacts of one time step and their charging state
        struct stepBatch
        {
            scalar time = 0;
            std::vector<impact> impacts;
            std::vector<label> round;
            label nRounds = 0;
            std::vector<double> qBefore, dq, area, qAfter;

            // The round being charged: members and SoA arrays
            std::vector<label> members;
            std::vector<double> u, r, q, bdq, barea, bafter;

            //- Asynchronous request: empty string or the error message
            std::future<std::string> future;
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

        //- Overlap the service request of a step with the next step
        bool asynchronous_;

        //- Write every impact record
        bool writeImpacts_;

        //- Service connection (service mode)
        std::unique_ptr<roughCharge::Client> client_;

        //- Local table (table mode)
        std::unique_ptr<roughCharge::Table> table_;

        //- Charge per parcel (C), keyed by (origProc, origId)
        chargeTable charge_;

        //- Impacts recorded in the current time step
        std::vector<impact> impacts_;

        //- The previous step's batch while its request is in flight
        std::unique_ptr<stepBatch> pending_;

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

        //- Connect / load the table (construction)
        void initialise();

        //- Service mode: health check, table request or status check
        void initialiseService();

        //- Table mode: read the exported table files
        void initialiseTable();

        //- Open the output files
        void makeFiles();

        //- The current impacts as a batch, with their rounds
        std::unique_ptr<stepBatch> makeBatch();

        //- Fill the SoA arrays of round rd (charges before from charge_)
        void prepareRound(stepBatch& b, const label rd) const;

        //- Charge the prepared round now (service or table)
        void chargeRound(stepBatch& b, const label rd);

        //- Start the prepared round's service request on a worker thread
        void launchRound(stepBatch& b, const label rd);

        //- Store the prepared round's answers (parcel charges, Qcharge)
        void applyRound(stepBatch& b);

        //- Write the step's impact records and statistics
        void finishStep(const stepBatch& b);

        //- Wait for the request in flight (if any) and finish its step
        void collect();

        //- Key of parcel (origProc, origId) in charge_
        static uint64_t parcelKey(const label origProc, const label origId)
        {
            return
                (static_cast<uint64_t>(static_cast<uint32_t>(origProc)) << 32)
              | static_cast<uint64_t>(static_cast<uint32_t>(origId));
        }

        //- Charge of parcel (origProc, origId), 0 if never charged
        double chargeOf(const label origProc, const label origId) const
        {
            const auto it = charge_.find(parcelKey(origProc, origId));
            return it == charge_.end() ? 0.0 : it->second;
        }

        //- Seed of the sample-mode request of round rd of this step
        uint64_t requestSeed(const label rd) const;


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
