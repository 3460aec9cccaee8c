/* Compares the `step` lines of two runs of tests/c/step.c (host and bare metal):
 *
 *   compare HOST.txt MCU.txt BOUND
 *
 * Fails unless both have the same steps with the same statuses and every action component
 * differs by at most BOUND (m/s or rad/s); prints the largest difference and how many
 * components are bit-identical. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_STEPS 4096

typedef struct {
    unsigned n;
    unsigned status[MAX_STEPS];
    unsigned v[MAX_STEPS], w[MAX_STEPS];
} run_t;

static float f32(unsigned bits) {
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static int load(const char *path, run_t *r) {
    FILE *f = fopen(path, "r");
    if (!f) {
        perror(path);
        return -1;
    }
    char line[256];
    r->n = 0;
    while (fgets(line, sizeof line, f)) {
        unsigned t, s, v, w;
        if (sscanf(line, "step %u status %u v %x w %x", &t, &s, &v, &w) != 4) continue;
        if (t != r->n || r->n >= MAX_STEPS) {
            fprintf(stderr, "%s: unexpected step %u\n", path, t);
            fclose(f);
            return -1;
        }
        r->status[r->n] = s;
        r->v[r->n] = v;
        r->w[r->n] = w;
        r->n++;
    }
    fclose(f);
    return 0;
}

static run_t a, b;

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s HOST.txt MCU.txt BOUND\n", argv[0]);
        return 2;
    }
    double bound = atof(argv[3]);
    if (load(argv[1], &a) || load(argv[2], &b)) return 1;
    if (a.n == 0 || a.n != b.n) {
        fprintf(stderr, "FAIL: %u host steps, %u bare-metal steps\n", a.n, b.n);
        return 1;
    }
    unsigned identical = 0;
    double worst = 0.0;
    for (unsigned t = 0; t < a.n; t++) {
        if (a.status[t] != b.status[t]) {
            fprintf(stderr, "FAIL: step %u: status %u on the host, %u bare metal\n", t,
                    a.status[t], b.status[t]);
            return 1;
        }
        identical += (a.v[t] == b.v[t]) + (a.w[t] == b.w[t]);
        double dv = fabs((double)f32(a.v[t]) - (double)f32(b.v[t]));
        double dw = fabs((double)f32(a.w[t]) - (double)f32(b.w[t]));
        if (!(dv <= bound && dw <= bound)) { /* NaN fails too */
            fprintf(stderr, "FAIL: step %u: action differs by %g / %g (bound %g)\n", t, dv, dw,
                    bound);
            return 1;
        }
        if (dv > worst) worst = dv;
        if (dw > worst) worst = dw;
    }
    printf("steps=%u bit_identical=%u/%u max_abs_action_diff=%.3g\n", a.n, identical, 2 * a.n,
           worst);
    return 0;
}
