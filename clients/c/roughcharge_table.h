/*
 * roughcharge C evaluator: charge of collisions from an `rctable` lookup-table file.
 *
 * C99, libc and libm only. Computes exactly what
 * roughcharge.core.interpolation.charge_collisions computes in mean mode (same bilinear
 * interpolation in (ln r, ln u), on ln|f| for a one-signed non-zero field and on f
 * otherwise; same operation order; same out-of-range policy, recorded in the file):
 *
 *     dq = sigma_q * A_r * (1 - q/q_inf)      (Matsusaka et al. 2010; PHYSICS.md section 6)
 *
 * with A_r = real_contact_area_m2_mean, q_inf = saturation_charge_C_mean and
 * sigma_q = charge_density_C_m2; where q_inf == 0 the factor is 1. Compile with
 * -ffp-contract=off (no fused multiply-add) for bit-level agreement with numpy.
 *
 * The file: `roughcharge table export TABLE.npz --format rctable -o FILE` or
 * GET /v1/tables/{id}/download?format=rctable; layout in
 * service/pipeline/rctable.py (magic "RCTABLE\0", version 1, axes, quantities, CRC-32,
 * verified by rc_table_open). Units: SI (m, m/s, m^2, C).
 *
 * Thread safety: an open table is read-only; rc_table_charge may be called concurrently on
 * one table, except that the message returned by rc_table_error belongs to the table
 * (concurrent failing calls overwrite it).
 */
#ifndef ROUGHCHARGE_TABLE_H
#define ROUGHCHARGE_TABLE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct rc_table rc_table;

/* Open and verify a table file. NULL on error, with a message in err (if errlen > 0). */
rc_table *rc_table_open(const char *path, char *err, size_t errlen);

/* Charge of n particle-wall collisions: normal impact velocity (m/s, > 0), particle
 * radius (m, > 0) and charge before the impact (C; NULL: uncharged) in; charge transferred
 * (C), real contact area (m^2) and charge after (C) out. 0 on success; nonzero on bad input
 * (non-finite or non-positive value, out of range under policy "error", charge overflowing
 * the rule), with rc_table_error(t) naming the field and index as the Python error does.
 * On failure the outputs are unspecified. */
int rc_table_charge(const rc_table *t, size_t n, const double *normal_velocity_m_s,
                    const double *radius_m, const double *charge_C, double *delta_charge_C,
                    double *real_contact_area_m2, double *charge_after_C);

/* Message of the last failing call on t ("" if none). */
const char *rc_table_error(const rc_table *t);

/* Accessors: sigma_q (C/m^2), out-of-range policy ("clamp", "error", "extrapolate"),
 * table id, number of nodes on the radius / velocity axis. */
double rc_table_charge_density(const rc_table *t);
const char *rc_table_out_of_range(const rc_table *t);
const char *rc_table_id(const rc_table *t);
size_t rc_table_n_radius(const rc_table *t);
size_t rc_table_n_velocity(const rc_table *t);

void rc_table_close(rc_table *t);

#ifdef __cplusplus
}
#endif

#endif /* ROUGHCHARGE_TABLE_H */
