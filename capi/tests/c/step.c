/* Steps a model through the C API on seeded scans and prints one line per step with the
 * action's bits, so a test can compare it with the Rust runtime bit for bit.
 *
 * Host:        step MODEL.vxs SEED STEPS WITH_POSE     (WITH_POSE: 1 passes a pose, 0 NULL)
 * Bare metal:  built with -DVXS_BARE_METAL; the model is linked in (vxs_test_model[]) and
 *              SEED / STEPS / WITH_POSE come from -DVXS_TEST_SEED=... etc.; output and exit go
 *              through the platform's vxs_test_write / vxs_test_exit (tests/c/mcu_start.c).
 *
 * Output (the scan generator is mirrored in tests/c_api.rs and python/test_vxs.py):
 *   workspace_bytes N
 *   step T status S v XXXXXXXX w XXXXXXXX     (S: the vxs_status; v, w: IEEE-754 bits)
 *   done steps=N
 * Compile with -ffp-contract=off: the generator's float arithmetic must round as in Rust. */
#include "vxs.h"

#include <stddef.h>
#include <stdint.h>

#ifdef VXS_BARE_METAL
void vxs_test_write(const char *s);
void vxs_test_exit(int status);
extern const uint8_t vxs_test_model[];
extern const uint8_t vxs_test_model_end[];
#ifndef VXS_TEST_WS_BYTES
#define VXS_TEST_WS_BYTES (512 * 1024)
#endif
static uint64_t workspace[VXS_TEST_WS_BYTES / 8];
#else
#include <stdio.h>
#include <stdlib.h>
static void vxs_test_write(const char *s) { fputs(s, stdout); }
#endif

#define MAX_BEAMS 720

static uint32_t rng_state;

/* xorshift32; the state must not be 0. */
static uint32_t next_u32(void) {
    uint32_t x = rng_state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    rng_state = x;
    return x;
}

/* Uniform in [0, 1), 24 bits: exact in float. */
static float next_unit(void) { return (float)(next_u32() >> 8) * (1.0f / 16777216.0f); }

/* Scan T of the sequence: even steps 720 beams at 0.5 degrees from -pi (counter-clockwise),
 * odd steps 500 beams at -0.72 degrees from 3.0 rad (clockwise, partial coverage); ranges
 * uniform in [0.2, 6.2) m with NaN, +inf and -inf sprinkled in (REP 117). */
static void make_scan(unsigned t, float *ranges, vxs_laser_scan *scan, vxs_pose2d *pose) {
    size_t n = (t % 2 == 0) ? 720 : 500;
    for (size_t i = 0; i < n; i++) {
        float r = 0.2f + 6.0f * next_unit();
        if (i % 37 == 5) r = __builtin_nanf("");
        if (i % 53 == 7) r = __builtin_inff();
        if (i % 71 == 11) r = -__builtin_inff();
        ranges[i] = r;
    }
    scan->ranges = ranges;
    scan->len = n;
    scan->angle_min = (t % 2 == 0) ? -3.14159265f : 3.0f;
    scan->angle_increment = (t % 2 == 0) ? 0.00872664626f : -0.0125663706f;
    scan->range_min = 0.1f;
    scan->range_max = 6.0f;
    pose->x = 0.05f * (float)t;
    pose->y = -0.02f * (float)t;
    pose->yaw = 0.03f * (float)t;
}

static void put_hex(char *dst, uint32_t v) {
    static const char digits[] = "0123456789abcdef";
    for (int i = 0; i < 8; i++) dst[i] = digits[(v >> (28 - 4 * i)) & 0xf];
}

static char *put_dec(char *dst, unsigned long v) {
    char tmp[24];
    int n = 0;
    do {
        tmp[n++] = (char)('0' + v % 10);
        v /= 10;
    } while (v != 0);
    while (n > 0) *dst++ = tmp[--n];
    return dst;
}

/* Copies `s` with its terminating NUL; returns the position of that NUL. */
static char *put_str(char *dst, const char *s) {
    while (*s) *dst++ = *s++;
    *dst = '\0';
    return dst;
}

static uint32_t bits(float f) {
    union {
        float f;
        uint32_t u;
    } c;
    c.f = f;
    return c.u;
}

static int run(const uint8_t *model, size_t model_len, void *ws, size_t ws_cap, uint32_t seed,
               unsigned steps, int with_pose) {
    char line[96];
    char *p;
    size_t need = 0;
    vxs_status s = vxs_workspace_bytes(model, model_len, &need);
    if (s != VXS_OK) {
        p = put_str(line, "FAIL vxs_workspace_bytes: ");
        p = put_str(p, vxs_status_str(s));
        put_str(p, "\n");
        vxs_test_write(line);
        return 1;
    }
    p = put_dec(put_str(line, "workspace_bytes "), need);
    put_str(p, "\n");
    vxs_test_write(line);
    if (need > ws_cap) {
        vxs_test_write("FAIL workspace buffer too small\n");
        return 1;
    }
    vxs_policy *policy = NULL;
    s = vxs_policy_init(model, model_len, ws, need, &policy);
    if (s != VXS_OK || policy == NULL) {
        p = put_str(line, "FAIL vxs_policy_init: ");
        p = put_str(p, vxs_status_str(s));
        put_str(p, "\n");
        vxs_test_write(line);
        return 1;
    }
    static float ranges[MAX_BEAMS];
    rng_state = seed ? seed : 1;
    for (unsigned t = 0; t < steps; t++) {
        vxs_laser_scan scan;
        vxs_pose2d pose;
        vxs_action a = {0.0f, 0.0f};
        make_scan(t, ranges, &scan, &pose);
        s = vxs_policy_step(policy, &scan, with_pose ? &pose : NULL, &a);
        p = put_dec(put_str(line, "step "), t);
        p = put_dec(put_str(p, " status "), (unsigned long)s);
        p = put_str(p, " v ");
        put_hex(p, bits(a.v));
        p = put_str(p + 8, " w ");
        put_hex(p, bits(a.w));
        put_str(p + 8, "\n");
        vxs_test_write(line);
    }
    p = put_dec(put_str(line, "done steps="), steps);
    put_str(p, "\n");
    vxs_test_write(line);
    return 0;
}

#ifdef VXS_BARE_METAL
int main(void) {
    size_t len = (size_t)(vxs_test_model_end - vxs_test_model);
    int rc = run(vxs_test_model, len, workspace, sizeof workspace, VXS_TEST_SEED, VXS_TEST_STEPS,
                 VXS_TEST_WITH_POSE);
    vxs_test_exit(rc);
    return rc;
}
#else
int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: %s MODEL SEED STEPS WITH_POSE\n", argv[0]);
        return 2;
    }
    FILE *f = fopen(argv[1], "rb");
    if (!f) {
        perror(argv[1]);
        return 2;
    }
    fseek(f, 0, SEEK_END);
    long len = ftell(f);
    fseek(f, 0, SEEK_SET);
    /* malloc's alignment (8 or 16) satisfies VXS_MODEL_ALIGN and VXS_WORKSPACE_ALIGN. */
    uint8_t *model = malloc(len > 0 ? (size_t)len : 1);
    if (!model || fread(model, 1, (size_t)len, f) != (size_t)len) {
        fprintf(stderr, "cannot read %s\n", argv[1]);
        return 2;
    }
    fclose(f);
    size_t need = 0;
    if (vxs_workspace_bytes(model, (size_t)len, &need) != VXS_OK) need = 0;
    void *ws = malloc(need > 0 ? need : 1);
    if (!ws) return 2;
    int rc = run(model, (size_t)len, ws, need, (uint32_t)strtoul(argv[2], NULL, 10),
                 (unsigned)strtoul(argv[3], NULL, 10), atoi(argv[4]));
    free(ws);
    free(model);
    return rc;
}
#endif
