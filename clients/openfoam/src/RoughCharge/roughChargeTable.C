/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: local lookup-table charging ("mode table")

    Mirrors core/interpolation.py (TableInterpolator, charge_collisions with
    out_of_range="clamp", mode="mean"). Keep both in step.
\*---------------------------------------------------------------------------*/

#include "roughChargeTable.H"

#include "IFstream.H"
#include "IOstreams.H"
#include "List.H"
#include "Tuple2.H"
#include "dictionary.H"
#include "error.H"
#include "scalar.H"
#include "token.H"

#include <algorithm>
#include <cmath>

// * * * * * * * * * * * * * * * * * * Axis * * * * * * * * * * * * * * * * //

Foam::roughCharge::Axis::Axis(const std::vector<double>& nodes, const word& name)
:
    nodes_(nodes),
    logNodes_(nodes.size()),
    n_(static_cast<long>(nodes.size())),
    lo_(0),
    hi_(0),
    uniform_(false),
    invStep_(0)
{
    if (n_ < 1)
    {
        FatalErrorInFunction
            << "roughCharge table axis " << name << " is empty"
            << exit(FatalError);
    }
    for (long k = 0; k < n_; ++k)
    {
        if (!(std::isfinite(nodes_[k]) && nodes_[k] > 0))
        {
            FatalErrorInFunction
                << "roughCharge table axis " << name << "[" << k << "] = "
                << nodes_[k] << " must be finite and > 0"
                << exit(FatalError);
        }
        if (k > 0 && !(nodes_[k] > nodes_[k-1]))
        {
            FatalErrorInFunction
                << "roughCharge table axis " << name
                << " must be strictly ascending (index " << k << ")"
                << exit(FatalError);
        }
        logNodes_[k] = std::log(nodes_[k]);
    }
    lo_ = logNodes_.front();
    hi_ = logNodes_.back();

    if (n_ >= 2)
    {
        // np.allclose(steps, steps[0], rtol=1e-9, atol=0)
        const double step0 = logNodes_[1] - logNodes_[0];
        uniform_ = true;
        for (long k = 1; k < n_; ++k)
        {
            const double step = logNodes_[k] - logNodes_[k-1];
            if (!(std::fabs(step - step0) <= 1e-9*std::fabs(step0)))
            {
                uniform_ = false;
                break;
            }
        }
        invStep_ = 1.0/step0;
        invWidth_.resize(n_ - 1);
        for (long k = 0; k + 1 < n_; ++k)
        {
            invWidth_[k] = 1.0/(logNodes_[k+1] - logNodes_[k]);
        }
    }
}


void Foam::roughCharge::Axis::locate(double v, long& idx, double& t) const
{
    if (n_ == 1)
    {
        idx = 0;
        t = 0;
        return;
    }
    // np.clip(logv, lo, hi)
    double logv = std::log(v);
    logv = std::min(std::max(logv, lo_), hi_);

    if (uniform_)
    {
        double pos = logv;
        pos -= lo_;
        pos *= invStep_;
        idx = static_cast<long>(pos);
        idx = std::min(std::max(idx, 0L), n_ - 2);
        t = pos - static_cast<double>(idx);
        return;
    }
    // np.searchsorted(log_nodes, logv, side="right") - 1
    idx = static_cast<long>
    (
        std::upper_bound(logNodes_.begin(), logNodes_.end(), logv)
      - logNodes_.begin()
    ) - 1;
    idx = std::min(std::max(idx, 0L), n_ - 2);
    t = logv - logNodes_[idx];
    t *= invWidth_[idx];
}


// * * * * * * * * * * * * * * * * * * Field * * * * * * * * * * * * * * * * //

Foam::roughCharge::Field::Field
(
    const std::vector<double>& values,
    long nR,
    long nV
)
{
    // Degenerate axes (one node) are padded by repetition, as in Python
    const long pR = std::max(nR, 2L);
    const long pV = std::max(nV, 2L);
    auto f = [&](long i, long j)
    {
        return values[std::min(i, nR - 1)*nV + std::min(j, nV - 1)];
    };

    const long nCells = (pR - 1)*(pV - 1);
    coef_.resize(4*nCells);
    mode_.resize(nCells);

    // One rule per field (continuity across cell edges): ln|f| when every
    // value is non-zero and of one sign, f itself otherwise
    bool positive = true;
    bool negative = true;
    for (const double x : values)
    {
        positive = positive && (x > 0);
        negative = negative && (x < 0);
    }
    const double sign = positive ? 1.0 : (negative ? -1.0 : 0.0);

    long cell = 0;
    for (long i = 0; i < pR - 1; ++i)
    {
        for (long j = 0; j < pV - 1; ++j, ++cell)
        {
            const double c[4] = {f(i, j), f(i+1, j), f(i, j+1), f(i+1, j+1)};
            double g[4];
            for (int k = 0; k < 4; ++k)
            {
                g[k] = (sign != 0) ? std::log(std::fabs(c[k])) : c[k];
            }
            // corners: g00 = g[0], g10 = g[1], g01 = g[2], g11 = g[3]
            coef_[4*cell + 0] = g[0];
            coef_[4*cell + 1] = g[1] - g[0];
            coef_[4*cell + 2] = g[2] - g[0];
            coef_[4*cell + 3] = g[3] - g[1] - g[2] + g[0];
            mode_[cell] = sign;
        }
    }
}


double Foam::roughCharge::Field::evaluate(long cell, double s, double t) const
{
    const double* c = &coef_[4*cell];
    // Same operation order as roughcharge.core.interpolation._evaluate_cells:
    // g = ((c3 s + c2) t + c0) + c1 s
    double g = c[3]*s;
    g += c[2];
    g *= t;
    g += c[0];
    g += c[1]*s;
    const double m = mode_[cell];
    if (m != 0)
    {
        g = std::exp(g);
        if (m < 0)
        {
            g = -g;
        }
    }
    return g;
}


// * * * * * * * * * * * * * * * * * * Table * * * * * * * * * * * * * * * * //

std::vector<double> Foam::roughCharge::Table::readQuantity
(
    const word& quantity,
    bool setAxes
)
{
    const fileName path(dir_/quantity);
    IFstream is(path);
    if (!is.good())
    {
        FatalErrorInFunction
            << "roughCharge table file " << path << " is missing or unreadable."
            << nl << "    Download the table's OpenFOAM export, e.g." << nl
            << "    curl -o table.tar.gz '<serviceUrl>/v1/tables/<id>/download"
            << "?format=openfoam' and unpack it into " << dir_
            << exit(FatalError);
    }

    // Optional FoamFile header
    token first(is);
    if (first.isWord() && first.wordToken() == "FoamFile")
    {
        dictionary header(is);
    }
    else
    {
        is.putBack(first);
    }

    List<Tuple2<scalar, List<Tuple2<scalar, scalar>>>> data(is);

    if (data.empty() || data[0].second().empty())
    {
        FatalErrorInFunction
            << "roughCharge table file " << path << " holds no values"
            << exit(FatalError);
    }

    const long nR = data.size();
    const long nV = data[0].second().size();
    std::vector<double> r(nR), u(nV), values(nR*nV);
    for (long j = 0; j < nV; ++j)
    {
        u[j] = data[0].second()[j].first();
    }
    for (long i = 0; i < nR; ++i)
    {
        r[i] = data[i].first();
        const List<Tuple2<scalar, scalar>>& row = data[i].second();
        if (static_cast<long>(row.size()) != nV)
        {
            FatalErrorInFunction
                << "roughCharge table file " << path << ": row " << i
                << " has " << row.size() << " velocities, expected " << nV
                << exit(FatalError);
        }
        for (long j = 0; j < nV; ++j)
        {
            if (row[j].first() != u[j])
            {
                FatalErrorInFunction
                    << "roughCharge table file " << path << ": row " << i
                    << " is on another velocity grid"
                    << exit(FatalError);
            }
            if (!std::isfinite(row[j].second()))
            {
                FatalErrorInFunction
                    << "roughCharge table file " << path << ": value ("
                    << i << ", " << j << ") is not finite"
                    << exit(FatalError);
            }
            values[i*nV + j] = row[j].second();
        }
    }

    if (setAxes)
    {
        radius_ = Axis(r, "radius_m");
        velocity_ = Axis(u, "normal_velocity_m_s");
        nVCells_ = std::max(nV - 1, 1L);
    }
    else if (r != radius_.nodes() || u != velocity_.nodes())
    {
        FatalErrorInFunction
            << "roughCharge table file " << path
            << " is on another (radius, velocity) grid than "
            << "real_contact_area_m2_mean"
            << exit(FatalError);
    }
    return values;
}


Foam::roughCharge::Table::Table(const fileName& dir)
:
    dir_(dir),
    nVCells_(1),
    sigma_(0)
{
    const fileName infoPath(dir_/"tableInfo");
    {
        IFstream is(infoPath);
        if (!is.good())
        {
            FatalErrorInFunction
                << "roughCharge table directory " << dir_
                << " has no tableInfo file (" << infoPath << ")." << nl
                << "    Point `table` at an unpacked OpenFOAM export of a "
                << "roughcharge table (GET /v1/tables/<id>/download"
                << "?format=openfoam)."
                << exit(FatalError);
        }
        dictionary info(is);
        if (!info.found("charge_density_C_m2"))
        {
            FatalIOErrorInFunction(info)
                << "tableInfo " << infoPath
                << " lacks the entry charge_density_C_m2"
                << exit(FatalIOError);
        }
        sigma_ = info.get<scalar>("charge_density_C_m2");
        if (info.found("tableId"))
        {
            tableId_ = word::validate(info.get<string>("tableId"));
        }
    }

    const std::vector<double> area = readQuantity("real_contact_area_m2_mean", true);
    const std::vector<double> sat = readQuantity("saturation_charge_C_mean", false);
    area_ = Field(area, radius_.size(), velocity_.size());
    saturation_ = Field(sat, radius_.size(), velocity_.size());
}


void Foam::roughCharge::Table::charge
(
    long n,
    const double* u,
    const double* r,
    const double* q,
    double* dq,
    double* area,
    double* qAfter
) const
{
    for (long k = 0; k < n; ++k)
    {
        if (!(u[k] > 0 && u[k] < INFINITY) || !(r[k] > 0 && r[k] < INFINITY))
        {
            FatalErrorInFunction
                << "roughCharge: impact " << k << " has normal velocity "
                << u[k] << " m/s and radius " << r[k]
                << " m; both must be finite and > 0"
                << exit(FatalError);
        }
        long ir, iu;
        double s, t;
        radius_.locate(r[k], ir, s);
        velocity_.locate(u[k], iu, t);
        long cell = ir*nVCells_;
        cell += iu;

        const double a = area_.evaluate(cell, s, t);
        const double qSat = saturation_.evaluate(cell, s, t);

        double d = a*sigma_;
        double factor = 1.0;
        if (qSat != 0)
        {
            factor = q[k]/qSat;
            factor = 1.0 - factor;
        }
        d *= factor;

        dq[k] = d;
        area[k] = a;
        qAfter[k] = q[k] + d;
        if (!std::isfinite(qAfter[k]))
        {
            FatalErrorInFunction
                << "roughCharge: impact " << k << ": charge " << q[k]
                << " C overflows the charge rule (|q/q_inf| too large)"
                << exit(FatalError);
        }
    }
}


// ************************************************************************* //
