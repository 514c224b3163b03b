/*
 * rc_charge: charge a batch of collisions from the command line through the C evaluator.
 *
 *   rc_charge TABLE.rctable IN.bin OUT.bin
 *
 * IN.bin:  u64 n, u64 has_charge (0/1), then f64 normal_velocity_m_s[n], f64 radius_m[n]
 *          and, if has_charge, f64 charge_C[n] (little-endian, native doubles).
 * OUT.bin: f64 delta_charge_C[n], f64 real_contact_area_m2[n], f64 charge_after_C[n].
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
    if (in == NULL || fread(head, sizeof head, 1, in) != 1 || head[0] > ((uint64_t)1 << 31)) {
        fprintf(stderr, "rc_charge: %s: unreadable input\n", argv[2]);
        if (in) fclose(in);
        rc_table_close(t);
        return 4;
    }
    uint64_t n = head[0];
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
