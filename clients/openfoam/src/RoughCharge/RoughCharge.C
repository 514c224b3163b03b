/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: triboelectric charging of parcels at walls
\*---------------------------------------------------------------------------*/

#include "RoughCharge.H"

#include "OSspecific.H"
#include "Pstream.H"
#include "stringListOps.H"
#include "wordRes.H"

#include <chrono>
#include <vector>

// * * * * * * * * * * * * * Private Member Functions * * * * * * * * * * * //

template<class CloudType>
Foam::label Foam::RoughCharge<CloudType>::applyToPatch
(
    const label globalPatchi
) const
{
    forAll(patchIDs_, i)
    {
        if (patchIDs_[i] == globalPatchi)
        {
            return i;
        }
    }
    return -1;
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::initialise()
{
    const Time& runTime = this->owner().mesh().time();

    if (serviceMode_)
    {
        client_.reset(new roughCharge::Client(serviceUrl_, timeout_));
        client_->checkHealth();

        fileName spec(tableId_);
        spec.expand();
        if (!spec.isAbsolute())
        {
            spec = runTime.globalPath()/spec;
        }
        const bool isSpecFile =
            tableId_.find('/') != std::string::npos
         || (tableId_.size() > 5 && tableId_.substr(tableId_.size() - 5) == ".json");

        if (isSpecFile)
        {
            if (!isFile(spec))
            {
                FatalErrorInFunction
                    << "roughCharge: table spec file " << spec
                    << " (entry table) does not exist" << exit(FatalError);
            }
            Info<< "roughCharge: requesting table for spec " << spec
                << " from " << serviceUrl_.c_str() << endl;
            tableId_ = client_->requestTable(spec, buildTimeout_);
        }
        else
        {
            if (client_->tableStatus(tableId_) != "ready")
            {
                client_->waitReady(tableId_, buildTimeout_);
            }
        }
        Info<< "roughCharge: service " << serviceUrl_.c_str()
            << ", table " << tableId_.c_str() << " ready" << endl;
    }
    else
    {
        fileName dir(tableId_);
        dir.expand();
        if (!dir.isAbsolute())
        {
            dir = runTime.globalPath()/dir;
        }
        if (!isDir(dir))
        {
            FatalErrorInFunction
                << "roughCharge: table directory " << dir
                << " (entry table, mode table) does not exist." << nl
                << "    Download and unpack the table's OpenFOAM export: "
                << "GET <serviceUrl>/v1/tables/<id>/download?format=openfoam"
                << exit(FatalError);
        }
        table_.reset(new roughCharge::Table(dir));
        Info<< "roughCharge: local table " << dir << " ("
            << label(table_->radius().size()) << " radii x "
            << label(table_->velocity().size()) << " velocities, sigma_q = "
            << table_->chargeDensity() << " C/m^2)" << endl;
    }
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::makeFiles()
{
    const Time& runTime = this->owner().mesh().time();
    const fileName dir(this->outputDir()/runTime.timeName());
    mkDir(dir);

    if (Pstream::master())
    {
        statsFile_.reset(new OFstream(dir/"charge.dat"));
        statsFile_().precision(17);
        statsFile_()
            << "# roughCharge statistics per time step (SI units: C)" << nl
            << "# time nImpacts nImpactsTotal nRequests nParcels nCharged "
            << "totalCharge_C meanCharge_C wallCharge_C" << nl;
    }
    if (writeImpacts_)
    {
        const word name
        (
            Pstream::parRun()
          ? "impacts_processor" + Foam::name(Pstream::myProcNo()) + ".dat"
          : "impacts.dat"
        );
        impactsFile_.reset(new OFstream(dir/name));
        impactsFile_().precision(17);
        impactsFile_()
            << "# roughCharge impacts (u_n: normal impact velocity, d: "
            << "diameter; SI units)" << nl
            << "# time origProc origId patch face u_n_m_s d_m nParticle "
            << "q_before_C dq_C area_m2 q_after_C" << nl;
    }
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::chargeImpacts()
{
    const label n = impacts_.size();
    if (n == 0)
    {
        return;
    }

    // Round of each impact: k-th impact of the same parcel in this step
    HashTable<label, labelPair, Hash<labelPair>> seen(2*n);
    std::vector<label> round(n);
    label nRounds = 0;
    for (label k = 0; k < n; ++k)
    {
        const labelPair key(impacts_[k].origProc, impacts_[k].origId);
        const label r = seen.lookup(key, 0);
        round[k] = r;
        seen.set(key, r + 1);
        nRounds = max(nRounds, r + 1);
    }

    std::vector<double> qBefore(n), dq(n), area(n), qAfter(n);
    std::vector<label> members;
    std::vector<double> u, rad, q, bdq, barea, bafter;
    const label timeIndex = this->owner().mesh().time().timeIndex();

    for (label rd = 0; rd < nRounds; ++rd)
    {
        members.clear();
        for (label k = 0; k < n; ++k)
        {
            if (round[k] == rd)
            {
                members.push_back(k);
            }
        }
        const label m = members.size();
        u.resize(m); rad.resize(m); q.resize(m);
        bdq.resize(m); barea.resize(m); bafter.resize(m);
        for (label j = 0; j < m; ++j)
        {
            const impact& imp = impacts_[members[j]];
            u[j] = imp.un;
            rad[j] = 0.5*imp.d;
            q[j] = charge_.lookup(labelPair(imp.origProc, imp.origId), 0.0);
        }

        if (serviceMode_)
        {
            const uint64_t seed =
                seed_ + static_cast<uint64_t>(timeIndex)*1000u + rd;
            client_->charge
            (
                tableId_, sampling_, seed, m, u.data(), rad.data(), q.data(),
                bdq.data(), barea.data(), bafter.data()
            );
            ++nBatches_;
        }
        else
        {
            table_->charge
            (
                m, u.data(), rad.data(), q.data(),
                bdq.data(), barea.data(), bafter.data()
            );
        }

        for (label j = 0; j < m; ++j)
        {
            const label k = members[j];
            const impact& imp = impacts_[k];
            qBefore[k] = q[j];
            dq[k] = bdq[j];
            area[k] = barea[j];
            qAfter[k] = bafter[j];
            charge_.set(labelPair(imp.origProc, imp.origId), bafter[j]);

            const scalar wallDq = -imp.nParticle*bdq[j];
            QPtr_->boundaryFieldRef()[imp.patchi][imp.facei] += wallDq;
            wallCharge_ += wallDq;
        }
    }

    if (impactsFile_.valid())
    {
        OFstream& os = impactsFile_();
        const scalar t = this->owner().mesh().time().value();
        const polyBoundaryMesh& pbm = this->owner().mesh().boundaryMesh();
        for (label k = 0; k < n; ++k)
        {
            const impact& imp = impacts_[k];
            os  << t << ' ' << imp.origProc << ' ' << imp.origId << ' '
                << pbm[imp.patchi].name() << ' ' << imp.facei << ' '
                << imp.un << ' ' << imp.d << ' ' << imp.nParticle << ' '
                << qBefore[k] << ' ' << dq[k] << ' ' << area[k] << ' '
                << qAfter[k] << nl;
        }
    }
}


// * * * * * * * * * * * * * Protected Member Functions  * * * * * * * * * * //

template<class CloudType>
void Foam::RoughCharge<CloudType>::write()
{
    if (QPtr_.valid())
    {
        QPtr_->write();
    }
    else
    {
        FatalErrorInFunction
            << "roughCharge: Qcharge field not valid" << abort(FatalError);
    }
}


// * * * * * * * * * * * * * * * * Constructors  * * * * * * * * * * * * * * //

template<class CloudType>
Foam::RoughCharge<CloudType>::RoughCharge
(
    const dictionary& dict,
    CloudType& owner,
    const word& modelName
)
:
    CloudFunctionObject<CloudType>(dict, owner, modelName, typeName),
    patchIDs_(),
    serviceMode_(true),
    serviceUrl_(),
    tableId_(),
    timeout_(this->coeffDict().template lookupOrDefault<scalar>("timeout", 10)),
    buildTimeout_
    (
        this->coeffDict().template lookupOrDefault<scalar>("buildTimeout", 600)
    ),
    sampling_(0),
    seed_(0),
    writeImpacts_
    (
        this->coeffDict().template lookupOrDefault<bool>("writeImpacts", true)
    ),
    charge_(1024),
    impacts_(),
    QPtr_(nullptr),
    nImpactsTotal_(0),
    nBatches_(0),
    wallCharge_(0),
    chargingSeconds_(0)
{
    const dictionary& cd = this->coeffDict();

    const word mode(cd.template lookupOrDefault<word>("mode", "service"));
    if (mode == "service")
    {
        serviceMode_ = true;
    }
    else if (mode == "table")
    {
        serviceMode_ = false;
    }
    else
    {
        FatalIOErrorInFunction(cd)
            << "roughCharge: mode must be 'service' or 'table', got '"
            << mode << "'" << exit(FatalIOError);
    }

    if (!cd.found("table"))
    {
        FatalIOErrorInFunction(cd)
            << "roughCharge: entry 'table' is missing: a table id or a spec "
            << "JSON file (mode service), or the directory of the table's "
            << "OpenFOAM export (mode table)" << exit(FatalIOError);
    }
    tableId_ = cd.template get<string>("table");

    if (serviceMode_)
    {
        serviceUrl_ = cd.template lookupOrDefault<string>
        (
            "serviceUrl", "http://127.0.0.1:8000"
        );
    }

    const word sampling(cd.template lookupOrDefault<word>("sampling", "mean"));
    if (sampling == "mean")
    {
        sampling_ = 0;
    }
    else if (sampling == "sample" && serviceMode_)
    {
        sampling_ = 1;
    }
    else
    {
        FatalIOErrorInFunction(cd)
            << "roughCharge: sampling must be 'mean' or (mode service only) "
            << "'sample', got '" << sampling << "'" << exit(FatalIOError);
    }
    const label seed = cd.template lookupOrDefault<label>("seed", 0);
    if (seed < 0)
    {
        FatalIOErrorInFunction(cd)
            << "roughCharge: seed must be >= 0" << exit(FatalIOError);
    }
    seed_ = static_cast<uint64_t>(seed);

    const wordList allPatchNames(owner.mesh().boundaryMesh().names());
    const wordReList patchNames(cd.lookup("patches"));
    labelHashSet uniqIds;
    for (const wordRe& re : patchNames)
    {
        labelList ids = findStrings(re, allPatchNames);
        if (ids.empty())
        {
            WarningInFunction
                << "roughCharge: no patch matches " << re << endl;
        }
        uniqIds.insert(ids);
    }
    patchIDs_ = uniqIds.sortedToc();
    if (patchIDs_.empty())
    {
        FatalIOErrorInFunction(cd)
            << "roughCharge: no patches selected (entry patches)"
            << exit(FatalIOError);
    }

    const fvMesh& mesh = owner.mesh();
    QPtr_.reset
    (
        new volScalarField
        (
            IOobject
            (
                owner.name() + "Qcharge",
                mesh.time().timeName(),
                mesh,
                IOobject::READ_IF_PRESENT,
                IOobject::NO_WRITE
            ),
            mesh,
            dimensionedScalar(dimCurrent*dimTime, Zero)
        )
    );

    initialise();
    makeFiles();
}


template<class CloudType>
Foam::RoughCharge<CloudType>::RoughCharge
(
    const RoughCharge<CloudType>& rc
)
:
    CloudFunctionObject<CloudType>(rc),
    patchIDs_(rc.patchIDs_),
    serviceMode_(rc.serviceMode_),
    serviceUrl_(rc.serviceUrl_),
    tableId_(rc.tableId_),
    timeout_(rc.timeout_),
    buildTimeout_(rc.buildTimeout_),
    sampling_(rc.sampling_),
    seed_(rc.seed_),
    writeImpacts_(false),
    charge_(rc.charge_),
    impacts_(),
    QPtr_(nullptr),
    nImpactsTotal_(0),
    nBatches_(0),
    wallCharge_(0),
    chargingSeconds_(0)
{
    // A copy (e.g. a cloned cloud) charges with the same table but writes
    // no files of its own
    if (serviceMode_)
    {
        client_.reset(new roughCharge::Client(serviceUrl_, timeout_));
    }
    else
    {
        table_.reset(new roughCharge::Table(*rc.table_));
    }
    if (rc.QPtr_.valid())
    {
        QPtr_.reset(new volScalarField(rc.QPtr_()));
    }
}


// * * * * * * * * * * * * * * * * Destructor  * * * * * * * * * * * * * * * //

template<class CloudType>
Foam::RoughCharge<CloudType>::~RoughCharge()
{
    if (statsFile_.valid())
    {
        Info<< "roughCharge: " << nImpactsTotal_ << " impacts charged in "
            << nBatches_ << " service batches, "
            << chargingSeconds_ << " s wall time in charging" << endl;
    }
}


// * * * * * * * * * * * * * * * Member Functions  * * * * * * * * * * * * * //

template<class CloudType>
Foam::scalar Foam::RoughCharge<CloudType>::parcelCharge
(
    const parcelType& p
) const
{
    return charge_.lookup(labelPair(p.origProc(), p.origId()), 0.0);
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::postPatch
(
    const parcelType& p,
    const polyPatch& pp,
    bool&
)
{
    const label patchi = pp.index();
    if (applyToPatch(patchi) == -1)
    {
        return;
    }

    vector nw;
    vector Up;
    // Outward patch normal and patch velocity at the parcel
    this->owner().patchData(p, pp, nw, Up);

    // Normal impact velocity (parcel relative to the wall, towards it)
    const scalar un = nw & (p.U() - Up);
    if (!(un > 0))
    {
        return;
    }

    impact imp;
    imp.origProc = p.origProc();
    imp.origId = p.origId();
    imp.patchi = patchi;
    imp.facei = pp.whichFace(p.face());
    imp.un = un;
    imp.d = p.d();
    imp.nParticle = p.nParticle();
    impacts_.append(imp);
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::postEvolve()
{
    const auto start = std::chrono::steady_clock::now();

    const label nLocal = impacts_.size();
    chargeImpacts();
    impacts_.clear();

    // Statistics over the parcels now in the cloud
    scalar total = 0;
    scalar nPart = 0;
    label nCharged = 0;
    for (const parcelType& p : this->owner())
    {
        const scalar q = parcelCharge(p);
        total += p.nParticle()*q;
        nPart += p.nParticle();
        if (q != 0)
        {
            ++nCharged;
        }
    }
    const label nImpacts = returnReduce(nLocal, sumOp<label>());
    nImpactsTotal_ += nImpacts;
    reduce(total, sumOp<scalar>());
    reduce(nPart, sumOp<scalar>());
    reduce(nCharged, sumOp<label>());
    const label nParcels = returnReduce(this->owner().nParcels(), sumOp<label>());
    const label nBatches = returnReduce(nBatches_, sumOp<label>());
    const scalar wallCharge = returnReduce(wallCharge_, sumOp<scalar>());

    if (statsFile_.valid())
    {
        statsFile_()
            << this->owner().mesh().time().value() << ' ' << nImpacts << ' '
            << nImpactsTotal_ << ' ' << nBatches << ' ' << nParcels << ' '
            << nCharged << ' ' << total << ' '
            << (nPart > 0 ? total/nPart : 0.0) << ' ' << wallCharge << endl;
    }

    chargingSeconds_ += std::chrono::duration<double>
    (
        std::chrono::steady_clock::now() - start
    ).count();

    CloudFunctionObject<CloudType>::postEvolve();
}


// ************************************************************************* //
