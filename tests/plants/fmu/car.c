/* A longitudinal car as an FMI 2.0 co-simulation FMU, for the FMU-plant tests.
 *
 * Inputs gas and brake (0..1) command a tractive force through a first-order lag T;
 * the car has mass m, aerodynamic drag k v^2 and rolling resistance c_r m g while moving.
 * Outputs: speed v (m/s), acceleration a (m/s^2). The start speed is the parameter v0.
 * doStep takes any step that is a whole multiple of the internal step H (1 ms) and
 * integrates with explicit Euler at H; other steps are refused (fmi2Error), like an FMU
 * with a fixed communication step.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_GAS, VR_BRAKE, VR_V, VR_A, VR_V0, VR_MASS, VR_T, VR_FTHR, VR_FBRK, VR_K, VR_CR, NVR };
#define H 1e-3

typedef struct {
    double r[NVR];
    double F;   /* actuator force state, N */
    double t;
    const fmi2CallbackFunctions *cb;
} Car;

typedef struct { double r[NVR]; double F, t; } State;

static void outputs(Car *c) {
    double m = c->r[VR_MASS], v = c->r[VR_V];
    double roll = v > 0.0 ? c->r[VR_CR] * m * 9.81 : 0.0;
    c->r[VR_A] = (c->F - c->r[VR_K] * v * v - roll) / m;
}

static void init_state(Car *c) {
    double m = c->r[VR_MASS], v0 = c->r[VR_V0];
    c->r[VR_V] = v0;
    /* steady: the actuator already holds the force that balances the resistances at v0 */
    c->F = c->r[VR_K] * v0 * v0 + (v0 > 0.0 ? c->r[VR_CR] * m * 9.81 : 0.0);
    c->t = 0.0;
    outputs(c);
}

static void defaults(Car *c) {
    memset(c->r, 0, sizeof c->r);
    c->r[VR_MASS] = 1500.0; c->r[VR_T] = 0.1; c->r[VR_FTHR] = 6000.0; c->r[VR_FBRK] = 12000.0;
    c->r[VR_K] = 0.42; c->r[VR_CR] = 0.012; c->r[VR_V0] = 0.0;
    init_state(c);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cats[]) { return fmi2OK; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    if (type != fmi2CoSimulation) return NULL;
    Car *c = calloc(1, sizeof(Car));
    if (!c) return NULL;
    c->cb = cb;
    defaults(c);
    return c;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDef, fmi2Real stop) { ((Car *)c)->t = start; return fmi2OK; }
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { init_state((Car *)c); return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { defaults((Car *)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NVR) return fmi2Error; value[i] = ((Car *)c)->r[vr[i]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NVR) return fmi2Error; ((Car *)c)->r[vr[i]] = value[i]; }
    return fmi2OK;
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) { return n ? fmi2Error : fmi2OK; }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]) { return n ? fmi2Error : fmi2OK; }

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    State *st = *s ? (State *)*s : malloc(sizeof(State));
    if (!st) return fmi2Error;
    memcpy(st->r, ((Car *)c)->r, sizeof st->r); st->F = ((Car *)c)->F; st->t = ((Car *)c)->t;
    *s = st;
    return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    State *st = (State *)s;
    memcpy(((Car *)c)->r, st->r, sizeof st->r); ((Car *)c)->F = st->F; ((Car *)c)->t = st->t;
    return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { free(*s); *s = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) { return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) { return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) { return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) { return fmi2Error; }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) { return fmi2Error; }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) { return fmi2Error; }

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real step, fmi2Boolean noSetPrior) {
    Car *c = (Car *)comp;
    double n_real = step / H;
    long n = lround(n_real);
    if (n < 1 || fabs(n_real - (double)n) > 1e-6) return fmi2Error;
    double gas = fmin(fmax(c->r[VR_GAS], 0.0), 1.0), brake = fmin(fmax(c->r[VR_BRAKE], 0.0), 1.0);
    double m = c->r[VR_MASS];
    for (long i = 0; i < n; i++) {
        double v = c->r[VR_V];
        double cmd = gas * c->r[VR_FTHR] - (v > 0.0 ? brake * c->r[VR_FBRK] : 0.0);
        c->F += H * (cmd - c->F) / c->r[VR_T];
        double roll = v > 0.0 ? c->r[VR_CR] * m * 9.81 : 0.0;
        double a = (c->F - c->r[VR_K] * v * v - roll) / m;
        v += H * a;
        if (v < 0.0) { v = 0.0; }
        c->r[VR_V] = v;
    }
    c->t = t + step;
    outputs(c);
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v) { return fmi2Error; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) { return fmi2Error; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v) { return fmi2Error; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) { return fmi2Error; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v) { return fmi2Error; }
