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
    if (serviceMode_)
    {
        client_.reset(new roughCharge::Client(serviceUrl_, timeout_));
        try
        {
            initialiseService();
        }
        catch (const std::exception& err)
        {
            FatalErrorInFunction
                << "roughCharge: " << err.what() << exit(FatalError);
        }
    }
    else
    {
        initialiseTable();
    }
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::initialiseService()
{
    const Time& runTime = this->owner().mesh().time();
    {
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
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::initialiseTable()
{
    const Time& runTime = this->owner().mesh().time();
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
std::unique_ptr<typename Foam::RoughCharge<CloudType>::stepBatch>
Foam::RoughCharge<CloudType>::makeBatch()
{
    std::unique_ptr<stepBatch> b(new stepBatch);
    b->time = this->owner().mesh().time().value();
    b->impacts.swap(impacts_);
    impacts_.clear();

    const label n = b->impacts.size();
    b->round.resize(n);
    b->qBefore.assign(n, 0);
    b->dq.assign(n, 0);
    b->area.assign(n, 0);
    b->qAfter.assign(n, 0);

    // Round of each impact: the k-th impact of the same parcel in this step
    std::unordered_map<uint64_t, label> seen(2*n + 1);
    for (label k = 0; k < n; ++k)
    {
        const label r =
            seen[parcelKey(b->impacts[k].origProc, b->impacts[k].origId)]++;
        b->round[k] = r;
        b->nRounds = max(b->nRounds, r + 1);
    }
    return b;
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::prepareRound
(
    stepBatch& b,
    const label rd
) const
{
    b.members.clear();
    for (label k = 0; k < label(b.impacts.size()); ++k)
    {
        if (b.round[k] == rd)
        {
            b.members.push_back(k);
        }
    }
    const label m = b.members.size();
    b.u.resize(m); b.r.resize(m); b.q.resize(m);
    b.bdq.resize(m); b.barea.resize(m); b.bafter.resize(m);
    for (label j = 0; j < m; ++j)
    {
        const impact& imp = b.impacts[b.members[j]];
        b.u[j] = imp.un;
        b.r[j] = 0.5*imp.d;
        b.q[j] = chargeOf(imp.origProc, imp.origId);
    }
}


template<class CloudType>
uint64_t Foam::RoughCharge<CloudType>::requestSeed(const label rd) const
{
    const label timeIndex = this->owner().mesh().time().timeIndex();
    return seed_ + 1000u*static_cast<uint64_t>(timeIndex) + static_cast<uint64_t>(rd);
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::chargeRound(stepBatch& b, const label rd)
{
    const label m = b.members.size();
    if (serviceMode_)
    {
        try
        {
            client_->charge
            (
                tableId_, sampling_, requestSeed(rd), m, b.u.data(),
                b.r.data(), b.q.data(), b.bdq.data(), b.barea.data(),
                b.bafter.data()
            );
        }
        catch (const std::exception& err)
        {
            FatalErrorInFunction
                << "roughCharge: " << err.what() << exit(FatalError);
        }
        ++nBatches_;
    }
    else
    {
        table_->charge
        (
            m, b.u.data(), b.r.data(), b.q.data(),
            b.bdq.data(), b.barea.data(), b.bafter.data()
        );
    }
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::launchRound(stepBatch& b, const label rd)
{
    roughCharge::Client* client = client_.get();
    stepBatch* batch = &b;
    const std::string id = tableId_;
    const uint32_t sampling = sampling_;
    const uint64_t seed = requestSeed(rd);

    b.future = std::async
    (
        std::launch::async,
        [client, batch, id, sampling, seed]() -> std::string
        {
            try
            {
                client->charge
                (
                    id, sampling, seed, batch->members.size(),
                    batch->u.data(), batch->r.data(), batch->q.data(),
                    batch->bdq.data(), batch->barea.data(),
                    batch->bafter.data()
                );
            }
            catch (const std::exception& err)
            {
                return std::string(err.what());
            }
            return std::string();
        }
    );
    ++nBatches_;
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::applyRound(stepBatch& b)
{
    volScalarField::Boundary& Qb = QPtr_->boundaryFieldRef();
    for (label j = 0; j < label(b.members.size()); ++j)
    {
        const label k = b.members[j];
        const impact& imp = b.impacts[k];
        b.qBefore[k] = b.q[j];
        b.dq[k] = b.bdq[j];
        b.area[k] = b.barea[j];
        b.qAfter[k] = b.bafter[j];
        charge_[parcelKey(imp.origProc, imp.origId)] = b.bafter[j];

        const scalar wallDq = -imp.nParticle*b.bdq[j];
        Qb[imp.patchi][imp.facei] += wallDq;
        wallCharge_ += wallDq;
    }
    b.members.clear();
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::finishStep(const stepBatch& b)
{
    const label n = b.impacts.size();

    if (impactsFile_.valid() && n > 0)
    {
        OFstream& os = impactsFile_();
        const polyBoundaryMesh& pbm = this->owner().mesh().boundaryMesh();
        for (label k = 0; k < n; ++k)
        {
            const impact& imp = b.impacts[k];
            os  << b.time << ' ' << imp.origProc << ' ' << imp.origId << ' '
                << pbm[imp.patchi].name() << ' ' << imp.facei << ' '
                << imp.un << ' ' << imp.d << ' ' << imp.nParticle << ' '
                << b.qBefore[k] << ' ' << b.dq[k] << ' ' << b.area[k] << ' '
                << b.qAfter[k] << nl;
        }
    }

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
    const label nImpacts = returnReduce(n, sumOp<label>());
    nImpactsTotal_ += nImpacts;
    reduce(total, sumOp<scalar>());
    reduce(nPart, sumOp<scalar>());
    reduce(nCharged, sumOp<label>());
    const label nParcels =
        returnReduce(label(this->owner().nParcels()), sumOp<label>());
    const label nBatches = returnReduce(nBatches_, sumOp<label>());
    const scalar wallCharge = returnReduce(wallCharge_, sumOp<scalar>());

    if (statsFile_.valid())
    {
        statsFile_()
            << b.time << ' ' << nImpacts << ' ' << nImpactsTotal_ << ' '
            << nBatches << ' ' << nParcels << ' ' << nCharged << ' '
            << total << ' ' << (nPart > 0 ? total/nPart : 0.0) << ' '
            << wallCharge << nl;
    }
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::collect()
{
    if (!pending_)
    {
        return;
    }
    std::unique_ptr<stepBatch> b(std::move(pending_));
    if (b->future.valid())
    {
        const std::string err = b->future.get();
        if (!err.empty())
        {
            FatalErrorInFunction
                << "roughCharge: " << err.c_str() << exit(FatalError);
        }
        applyRound(*b);
    }
    finishStep(*b);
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
    asynchronous_
    (
        this->coeffDict().template lookupOrDefault<bool>("asynchronous", true)
    ),
    writeImpacts_
    (
        this->coeffDict().template lookupOrDefault<bool>("writeImpacts", true)
    ),
    charge_(),
    impacts_(),
    pending_(),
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
    asynchronous_(false),
    writeImpacts_(false),
    charge_(rc.charge_),
    impacts_(),
    pending_(),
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
    if (pending_)
    {
        // Normally collected at the last step; finish a step left in flight
        std::unique_ptr<stepBatch> b(std::move(pending_));
        if (b->future.valid())
        {
            const std::string err = b->future.get();
            if (err.empty())
            {
                applyRound(*b);
            }
            else
            {
                WarningInFunction << "roughCharge: " << err.c_str() << endl;
            }
        }
    }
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
    return chargeOf(p.origProc(), p.origId());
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
    impacts_.push_back(imp);
}


template<class CloudType>
void Foam::RoughCharge<CloudType>::postEvolve()
{
    const auto start = std::chrono::steady_clock::now();
    const Time& runTime = this->owner().mesh().time();

    // The previous step's answers first: this step's impacts need them
    collect();

    std::unique_ptr<stepBatch> b(makeBatch());

    // Overlap with the next step unless the results are needed now (write
    // time: Qcharge; last step). The decision is the same on every processor.
    const bool moreSteps =
        runTime.value() < runTime.endTime().value() - 0.5*runTime.deltaTValue();
    const bool overlap =
        serviceMode_ && asynchronous_ && moreSteps && !runTime.writeTime();

    for (label rd = 0; rd < b->nRounds; ++rd)
    {
        prepareRound(*b, rd);
        if (overlap && rd == b->nRounds - 1)
        {
            launchRound(*b, rd);
        }
        else
        {
            chargeRound(*b, rd);
            applyRound(*b);
        }
    }

    if (overlap)
    {
        pending_ = std::move(b);
    }
    else
    {
        finishStep(*b);
        if (statsFile_.valid())
        {
            statsFile_().flush();
        }
    }

    chargingSeconds_ += std::chrono::duration<double>
    (
        std::chrono::steady_clock::now() - start
    ).count();

    CloudFunctionObject<CloudType>::postEvolve();
}


// ************************************************************************* //
