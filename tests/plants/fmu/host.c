/* A minimal FMI 2.0 co-simulation host without Python, for the exported controller FMU.
 *
 *   host <shared object> <guid> <h> <inputs.bin> <outputs.bin> [repeat]
 *
 * inputs.bin: n rows of 8 doubles (v_ref, a_ref, jerk_ref, v_m, a_m, gear, shift, pedal_applied);
 * outputs.bin: n rows of 12 doubles, the Real outputs with value references 10..21. Per sample:
 * set the inputs, read the outputs, doStep. With repeat > 1 the sequence is run that many times
 * more (reset between runs) and the time per sample is printed to stdout, in nanoseconds.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "fmi2Functions.h"

#define NIN 8
#define NOUT 12

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)category;
    fprintf(stderr, "[%s] status %d: %s\n", name, (int)status, message);
}

#define LOAD(T, f) T f = (T)dlsym(so, #f); if (!f) { fprintf(stderr, "missing %s\n", #f); return 2; }

static int run(void *so, fmi2Component c, double h, const double *in, double *out, long n) {
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)dlsym(so, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)dlsym(so, "fmi2GetReal");
    fmi2SetIntegerTYPE *set_int = (fmi2SetIntegerTYPE *)dlsym(so, "fmi2SetInteger");
    fmi2SetBooleanTYPE *set_bool = (fmi2SetBooleanTYPE *)dlsym(so, "fmi2SetBoolean");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)dlsym(so, "fmi2DoStep");
    const fmi2ValueReference in_vr[6] = {0, 1, 2, 3, 4, 5}, gear_vr = 0, shift_vr = 0;
    fmi2ValueReference out_vr[NOUT];
    for (int j = 0; j < NOUT; j++) out_vr[j] = (fmi2ValueReference)(10 + j);
    for (long k = 0; k < n; k++) {
        const double *r = in + k * NIN;
        double real_in[6] = {r[0], r[1], r[2], r[3], r[4], r[7]};
        fmi2Integer gear = (fmi2Integer)r[5];
        fmi2Boolean shift = r[6] > 0.5 ? fmi2True : fmi2False;
        if (set_real(c, in_vr, 6, real_in) != fmi2OK || set_int(c, &gear_vr, 1, &gear) != fmi2OK
            || set_bool(c, &shift_vr, 1, &shift) != fmi2OK || get_real(c, out_vr, NOUT, out + k * NOUT) != fmi2OK
            || do_step(c, (double)k * h, h, fmi2True) != fmi2OK) {
            fprintf(stderr, "call failed at sample %ld\n", k);
            return 3;
        }
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 6) { fprintf(stderr, "usage: host so guid h inputs.bin outputs.bin [repeat]\n"); return 2; }
    void *so = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!so) { fprintf(stderr, "dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi2InstantiateTYPE *, fmi2Instantiate)
    LOAD(fmi2SetupExperimentTYPE *, fmi2SetupExperiment)
    LOAD(fmi2EnterInitializationModeTYPE *, fmi2EnterInitializationMode)
    LOAD(fmi2ExitInitializationModeTYPE *, fmi2ExitInitializationMode)
    LOAD(fmi2ResetTYPE *, fmi2Reset)
    LOAD(fmi2TerminateTYPE *, fmi2Terminate)
    LOAD(fmi2FreeInstanceTYPE *, fmi2FreeInstance)
    double h = atof(argv[3]);
    long repeat = argc > 6 ? atol(argv[6]) : 1;
    FILE *f = fopen(argv[4], "rb");
    if (!f) { perror(argv[4]); return 2; }
    fseek(f, 0, SEEK_END);
    long n = ftell(f) / (long)(NIN * sizeof(double));
    fseek(f, 0, SEEK_SET);
    double *in = malloc((size_t)n * NIN * sizeof(double)), *out = malloc((size_t)n * NOUT * sizeof(double));
    if (!in || !out || fread(in, sizeof(double), (size_t)n * NIN, f) != (size_t)n * NIN) { fprintf(stderr, "read\n"); return 2; }
    fclose(f);
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("host", fmi2CoSimulation, argv[2], "", &cb, fmi2False, fmi2False);
    if (!c) { fprintf(stderr, "instantiate failed\n"); return 3; }
    fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    fmi2EnterInitializationMode(c);
    fmi2ExitInitializationMode(c);
    int rc = run(so, c, h, in, out, n);
    if (rc) return rc;
    if (repeat > 1) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (long r = 0; r < repeat; r++) {
            fmi2Reset(c);
            fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
            fmi2EnterInitializationMode(c);
            fmi2ExitInitializationMode(c);
            if ((rc = run(so, c, h, in, out, n))) return rc;
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / ((double)repeat * (double)n);
        printf("%.1f\n", ns);
    }
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    f = fopen(argv[5], "wb");
    if (!f || fwrite(out, sizeof(double), (size_t)n * NOUT, f) != (size_t)n * NOUT) { fprintf(stderr, "write\n"); return 2; }
    fclose(f);
    dlclose(so);
    return 0;
}
