/*
 * rc_charge: charge a batch of collisions from the command line through the C evaluator.
 *
 *   rc_charge TABLE.rctable IN.bin OUT.bin
 *
 * IN.bin:  u64 n, u64 has_charge (0/1), then f64 normal_velocity_m_s[n], f64 radius_m[n]
 *          and, if has_charge, f64 charge_C[n] (little-endian, native doubles).
 * OUT.bin: f64 delta_charge_C[n], f64 real_contact_area_m2[n], f64 charge_after_C[n].
 * A particle-particle batch (rc_table_charge_pp): IN.bin is u64 n, u64 flags (4, plus 1 if
 * charge_C is given, plus 2 if charge_b_C is given), then f64 normal_velocity_m_s[n], radius_m[n], radius_b_m[n], [charge_C[n]],
 * [charge_b_C[n]]; OUT.bin is f64 delta_charge_C[n], delta_charge_b_C[n],
 * real_contact_area_m2[n], charge_after_C[n], charge_b_after_C[n] (rc_table_charge_pp).
 * Exit status 0 on success; 2 if the table does not open, 3 if the batch is rejected,
 * 4 on an unreadable IN.bin / unwritable OUT.bin; the message goes to stderr.
 * Used by tests/test_c_evaluator.py (also under -fsanitize=address,undefined).
 */
#include "roughcharge_table.h"

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

static double *read_doubles(FILE *fp, uint64_t n) {
    double *x = malloc((size_t)(n ? n : 1) * sizeof(double));
    if (x != NULL && fread(x, sizeof(double), (size_t)n, fp) != (size_t)n) {
        free(x);
        return NULL;
    }
    return x;
}

static int write_doubles(const char *path, const double *x, size_t count) {
    FILE *fo = fopen(path, "wb");
    int bad = fo == NULL || fwrite(x, sizeof(double), count, fo) != count;
    if (fo) bad |= fclose(fo) != 0;
    if (bad) fprintf(stderr, "rc_charge: %s: cannot write\n", path);
    return bad ? 4 : 0;
}

/* the particle-particle batch: rc_table_charge_pp */
static int charge_pp(const rc_table *t, FILE *in, uint64_t n, uint64_t flags, const char *in_path,
                     const char *out_path) {
    double *x[5] = {NULL, NULL, NULL, NULL, NULL}; /* u, ra, rb, qa, qb */
    int ok = 1;
    for (int k = 0; k < 5; ++k)
        if (k < 3 || (flags >> (k - 3) & 1u)) {
            x[k] = read_doubles(in, n);
            ok = ok && x[k] != NULL;
        }
    double *out = malloc((size_t)(n ? 5 * n : 1) * sizeof(double));
    int status = 0;
    if (!ok || out == NULL) {
        fprintf(stderr, "rc_charge: %s: truncated input\n", in_path);
        status = 4;
    } else if (rc_table_charge_pp(t, (size_t)n, x[0], x[1], x[2], x[3], x[4], out, out + n,
                                  out + 2 * n, out + 3 * n, out + 4 * n) != 0) {
        fprintf(stderr, "rc_charge: %s\n", rc_table_error(t));
        status = 3;
    } else {
        status = write_doubles(out_path, out, (size_t)(5 * n));
    }
    for (int k = 0; k < 5; ++k) free(x[k]);
    free(out);
    return status;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s TABLE.rctable IN.bin OUT.bin\n", argv[0]);
        return 1;
    }
    char err[512];
    rc_table *t = rc_table_open(argv[1], err, sizeof err);
    if (t == NULL) {
        fprintf(stderr, "rc_charge: %s\n", err);
        return 2;
    }
    FILE *in = fopen(argv[2], "rb");
    uint64_t head[2];
    if (in == NULL || fread(head, sizeof head, 1, in) != 1 || head[0] > ((uint64_t)1 << 31) ||
        head[1] > 7 || (head[1] > 1 && !(head[1] & 4u))) {
        fprintf(stderr, "rc_charge: %s: unreadable input\n", argv[2]);
        if (in) fclose(in);
        rc_table_close(t);
        return 4;
    }
    uint64_t n = head[0];
    if (head[1] & 4u) {
        int status = charge_pp(t, in, n, head[1], argv[2], argv[3]);
        fclose(in);
        rc_table_close(t);
        return status;
    }
    double *u = read_doubles(in, n), *r = read_doubles(in, n);
    double *q = head[1] ? read_doubles(in, n) : NULL;
    fclose(in);
    double *out = malloc((size_t)(n ? 3 * n : 1) * sizeof(double));
    int status = 0;
    if (u == NULL || r == NULL || (head[1] && q == NULL) || out == NULL) {
        fprintf(stderr, "rc_charge: %s: truncated input\n", argv[2]);
        status = 4;
    } else if (rc_table_charge(t, (size_t)n, u, r, q, out, out + n, out + 2 * n) != 0) {
        fprintf(stderr, "rc_charge: %s\n", rc_table_error(t));
        status = 3;
    } else {
        FILE *fo = fopen(argv[3], "wb");
        if (fo == NULL || fwrite(out, sizeof(double), (size_t)(3 * n), fo) != (size_t)(3 * n)) {
            fprintf(stderr, "rc_charge: %s: cannot write\n", argv[3]);
            status = 4;
        }
        if (fo) fclose(fo);
    }
    free(u);
    free(r);
    free(q);
    free(out);
    rc_table_close(t);
    return status;
}
