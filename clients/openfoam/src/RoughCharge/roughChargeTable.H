/*---------------------------------------------------------------------------*\
    roughcharge OpenFOAM client: local lookup-table charging ("mode table")

Class
    Foam::roughCharge::Table

Description
    A roughcharge lookup table read from the OpenFOAM export of the service
    (GET /v1/tables/{id}/download?format=openfoam): interpolation2DTable files
    with x = particle radius (m, outer list) and y = normal impact velocity
    (m/s, inner list), one file per quantity, plus the `tableInfo` dictionary
    holding charge_density_C_m2 (C/m^2).

    Interpolation and the charge rule mirror core/interpolation.py exactly
    (same formulas, same order of floating-point operations):

      - bilinear in (ln r, ln u); on ln|f| (sign kept) when every value of
        the quantity is non-zero and of one sign, i.e. a local power law per
        cell; linear in f for a quantity with a zero or both signs anywhere
        (the rule is chosen per quantity, so the interpolant is continuous);
      - out-of-range queries are clamped to the grid edge (the service's
        default policy "clamp");
      - log-uniform axes (steps equal to 1e-9 relative) are located by
        arithmetic, others by binary search (t = (ln x - ln x_i)/(ln x_i+1 -
        ln x_i) through the cell's precomputed inverse width);
      - dq = sigma_q A_r (1 - q/q_inf) (Matsusaka et al. 2010; Jantac et al.,
        PHYSICS.md section 6), A_r = real_contact_area_m2_mean,
        q_inf = saturation_charge_C_mean, sigma_q = charge_density_C_m2.

    Units: SI (m, m/s, m^2, C, C/m^2).

SourceFiles
    roughChargeTable.C

\*---------------------------------------------------------------------------*/

#ifndef roughChargeTable_H
#define roughChargeTable_H

#include "fileName.H"
#include "word.H"

#include <vector>

namespace Foam
{
namespace roughCharge
{

/*---------------------------------------------------------------------------*\
                     Class roughCharge::Axis Declaration
\*---------------------------------------------------------------------------*/

//- One ascending grid axis (ln-space cell location), as roughcharge.core.interpolation._Axis
class Axis
{
    std::vector<double> nodes_;
    std::vector<double> logNodes_;
    std::vector<double> invWidth_;
    long n_;
    double lo_;
    double hi_;
    bool uniform_;
    double invStep_;

public:

    Axis() : n_(0), lo_(0), hi_(0), uniform_(false), invStep_(0) {}

    //- Construct from strictly ascending positive nodes (FatalError otherwise)
    Axis(const std::vector<double>& nodes, const word& name);

    long size() const { return n_; }

    const std::vector<double>& nodes() const { return nodes_; }

    //- Cell index (0 ... n-2) and fractional position t of value v (clamped)
    void locate(double v, long& idx, double& t) const;
};


/*---------------------------------------------------------------------------*\
                     Class roughCharge::Field Declaration
\*---------------------------------------------------------------------------*/

//- Per-cell bilinear coefficients of one tabulated quantity
class Field
{
    //- c0, c1, c2, c3 per cell: g = c0 + c1 s + c2 t + c3 s t
    std::vector<double> coef_;

    //- +1 / -1: g is ln|f| with that sign; 0: g is f
    std::vector<double> mode_;

public:

    Field() = default;

    //- Construct from values[i*nV + j] at (radius i, velocity j)
    Field(const std::vector<double>& values, long nR, long nV);

    //- Interpolant in cell `cell` at fractional position (s, t)
    double evaluate(long cell, double s, double t) const;
};


/*---------------------------------------------------------------------------*\
                     Class roughCharge::Table Declaration
\*---------------------------------------------------------------------------*/

class Table
{
    fileName dir_;
    Axis radius_;
    Axis velocity_;
    long nVCells_;
    Field area_;
    Field saturation_;
    double sigma_;
    word tableId_;

    //- Read one interpolation2DTable file; sets or checks the axes
    std::vector<double> readQuantity(const word& quantity, bool setAxes);

public:

    //- Read `real_contact_area_m2_mean`, `saturation_charge_C_mean` and
    //  `tableInfo` from directory dir (FatalError naming the missing file)
    explicit Table(const fileName& dir);

    //- Charge density sigma_q (C/m^2)
    double chargeDensity() const { return sigma_; }

    //- Table id recorded in tableInfo (empty if absent)
    const word& tableId() const { return tableId_; }

    const Axis& radius() const { return radius_; }
    const Axis& velocity() const { return velocity_; }

    //- Charge of n collisions: normal velocity u (m/s), radius r (m),
    //  charge before q (C) -> dq (C), real contact area (m^2), q after (C)
    void charge
    (
        long n,
        const double* u,
        const double* r,
        const double* q,
        double* dq,
        double* area,
        double* qAfter
    ) const;
};


} // End namespace roughCharge
} // End namespace Foam

#endif

// ************************************************************************* //
