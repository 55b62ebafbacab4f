/* FMI 2.0 co-simulation interface of an exported ulmlpv controller (ulmlpv export-fmu).
 *
 * One controller sample per communication step, which must be the design's sample time
 * ULMLPV_H (another step is refused with fmi2Error). The outputs depend on this step's
 * inputs (direct feedthrough): set the inputs (the plant's measurements at t and the
 * references), read the outputs (the sample at t is computed then, once), give the plant the
 * pedal, then call fmi2DoStep(t, h), which keeps that sample's state. So in each macro step
 * the controller runs before the plant. The applied pedal the next sample sees is the
 * controller's own output after saturation and the actuation layer, or, with the parameter
 * external_pedal_feedback, the input pedal_applied (a host that limits the pedal further).
 *
 * The design's data is static (ulmlpv_data.c, written by the exporter); no allocation but the
 * instance, no file, no Python.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "ulmlpv_data.h"
#include "ulmlpv_kernel.h"
#include "ulmlpv_layout.h"

enum { R_VREF, R_AREF, R_JERK, R_VM, R_AM, R_PEDAL_APPLIED, N_RIN };
enum { R_PEDAL = 10, R_THROTTLE, R_BRAKE, R_COMMAND, R_ULPV, R_UULM, R_UFF, R_RHO_B, R_RHO_PD, R_DELTA_HAT,
       R_HOLD, R_UNOMREF, R_END };
enum { I_GEAR = 0 };
enum { B_SHIFT = 0, B_EXTERNAL = 1 };
#define N_ROUT (R_END - R_PEDAL)

typedef enum { INSTANTIATED, INITIALISATION, STEPPING, TERMINATED, FAILED } Phase;

typedef struct {
    double cs[ULMLPV_NCS];  /* controller state */
    double as[N_ASTATE];    /* actuation-layer state */
    double u_applied;       /* pedal applied over the previous sample, % */
    int started;            /* the first sample has been taken */
} Core;

typedef struct {
    Core now, next;          /* state at the start of this step; after its sample */
    int next_valid;          /* next holds this step's sample for the inputs as they are */
    double rin[N_RIN];
    int gear, shift, external;
    double rout[N_ROUT];
    double t;
    Phase phase;
    double work[ULMLPV_NWORK];
    const fmi2CallbackFunctions *cb;
    char name[128];
} Instance;

static void say(Instance *c, fmi2Status status, const char *category, const char *msg) {
    if (c->cb && c->cb->logger) c->cb->logger(c->cb->componentEnvironment, c->name, status, category, "%s", msg);
}

static void defaults(Instance *c) {
    memset(&c->now, 0, sizeof c->now);
    ulmlpv_actuation_initial_state(c->now.as);
    c->next = c->now;
    c->next_valid = 0;
    memset(c->rin, 0, sizeof c->rin);
    memset(c->rout, 0, sizeof c->rout);
    c->gear = 0;
    c->shift = 0;
    c->external = 0;
    c->t = 0.0;
    c->phase = INSTANTIATED;
}

static double py_max(double a, double b) { return b > a ? b : a; }

/* This step's controller sample, from the committed state and the inputs as they are now. */
static fmi2Status evaluate(Instance *c) {
    double meas[M_EXTRA + 1], out[8], u;
    Core *n = &c->next;
    *n = c->now;
    if (!n->started) {
        ulmlpv_initial_state(n->cs, ULMLPV_CPARAMS, c->rin[R_VREF]);
        n->started = 1;
    }
    meas[M_T] = c->t;
    meas[M_VREF] = c->rin[R_VREF];
    meas[M_AREF] = c->rin[R_AREF];
    meas[M_VM] = c->rin[R_VM];
    meas[M_AM] = c->rin[R_AM];
    meas[M_GEAR] = (double)c->gear;
    meas[M_WE] = 0.0;
    meas[M_UPREV] = c->external ? c->rin[R_PEDAL_APPLIED] : n->u_applied;
    meas[M_SHIFT] = c->shift ? 1.0 : 0.0;
    meas[M_EXTRA] = ULMLPV_HAS_NOMREF
        ? ulmlpv_u_nomref(ULMLPV_NOMINAL, c->rin[R_VREF], c->rin[R_AREF], c->rin[R_JERK]) : 0.0;
    for (int i = 0; i < M_EXTRA; i++) {
        if (!isfinite(meas[i])) {
            char msg[160];
            snprintf(msg, sizeof msg, "input %d (ulmlpv.boundary slot) is not finite at t = %g s", i, c->t);
            say(c, fmi2Error, "logStatusError", msg);
            return fmi2Error;
        }
    }
    ulmlpv_controller_step(n->cs, ULMLPV_CPARAMS, meas, out, c->work);
    if (!isfinite(out[0])) {
        char msg[160];
        snprintf(msg, sizeof msg, "the pedal command is not finite at t = %g s (the loop has diverged)", c->t);
        say(c, fmi2Error, "logStatusError", msg);
        return fmi2Error;
    }
    u = ulmlpv_actuation_step(n->as, ULMLPV_APARAMS, out[0], ULMLPV_H);
    n->u_applied = u;
    c->rout[R_PEDAL - R_PEDAL] = u;
    c->rout[R_THROTTLE - R_PEDAL] = py_max(u, 0.0) / 100.0;
    c->rout[R_BRAKE - R_PEDAL] = py_max(-u, 0.0) / 100.0;
    c->rout[R_COMMAND - R_PEDAL] = out[0] < -PEDAL_LIMIT_PCT ? -PEDAL_LIMIT_PCT
                                 : (out[0] > PEDAL_LIMIT_PCT ? PEDAL_LIMIT_PCT : out[0]);
    for (int i = 1; i < 8; i++) c->rout[R_ULPV - R_PEDAL + i - 1] = out[i];
    c->rout[R_UNOMREF - R_PEDAL] = meas[M_EXTRA];
    c->next_valid = 1;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI 2.0 common functions */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String location,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean logging) {
    Instance *c;
    (void)location; (void)visible; (void)logging;
    if (type != fmi2CoSimulation) return NULL;
    if (!guid || strcmp(guid, ULMLPV_GUID) != 0) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                       "GUID %s does not match this FMU's %s", guid ? guid : "(none)", ULMLPV_GUID);
        return NULL;
    }
    /* the static sizes the exporter wrote must be the ones the kernel computes from the data */
    if (ulmlpv_state_size(ULMLPV_CPARAMS) != ULMLPV_NCS || ulmlpv_work_size(ULMLPV_CPARAMS) > ULMLPV_NWORK
        || (long)ULMLPV_CPARAMS[H_NP] > ULMLPV_MAX_PAR) {
        if (cb && cb->logger)
            cb->logger(cb->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                       "the FMU's data does not fit its buffers: export it again with this ulmlpv");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->cb = cb;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    defaults(c);
    return c;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Instance *c = (Instance *)comp;
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    c->t = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    ((Instance *)comp)->phase = INITIALISATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    c->phase = STEPPING;
    c->next_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    ((Instance *)comp)->phase = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    defaults(c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] < N_RIN) {
            value[i] = c->rin[vr[i]];
        } else if (vr[i] >= R_PEDAL && vr[i] < R_END) {
            if (c->phase == STEPPING && !c->next_valid && evaluate(c) != fmi2OK) {
                c->phase = FAILED;
                return fmi2Error;
            }
            value[i] = c->rout[vr[i] - R_PEDAL];
        } else {
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] >= N_RIN) return fmi2Error;
        c->rin[vr[i]] = value[i];
    }
    c->next_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Integer value[]) {
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != I_GEAR) return fmi2Error;
        value[i] = ((Instance *)comp)->gear;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != I_GEAR) return fmi2Error;
        c->gear = value[i];
    }
    c->next_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    Instance *c = (Instance *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == B_SHIFT) value[i] = c->shift ? fmi2True : fmi2False;
        else if (vr[i] == B_EXTERNAL) value[i] = c->external ? fmi2True : fmi2False;
        else return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    Instance *c = (Instance *)comp;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == B_SHIFT) {
            c->shift = value[i] != fmi2False;
        } else if (vr[i] == B_EXTERNAL) {
            if (c->phase == STEPPING) {
                say(c, fmi2Error, "logStatusError", "external_pedal_feedback is a parameter: set it before initialisation");
                return fmi2Error;
            }
            c->external = value[i] != fmi2False;
        } else {
            return fmi2Error;
        }
    }
    c->next_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)c; (void)vr; (void)value;
    return n ? fmi2Error : fmi2OK;
}

/* ------------------------------------------------------------------ FMU state: the whole instance but its callbacks */
typedef struct {
    Core now, next;
    int next_valid;
    double rin[N_RIN];
    int gear, shift, external;
    double rout[N_ROUT];
    double t;
    Phase phase;
} Snapshot;

static void take(const Instance *c, Snapshot *s) {
    s->now = c->now; s->next = c->next; s->next_valid = c->next_valid;
    memcpy(s->rin, c->rin, sizeof s->rin);
    s->gear = c->gear; s->shift = c->shift; s->external = c->external;
    memcpy(s->rout, c->rout, sizeof s->rout);
    s->t = c->t; s->phase = c->phase;
}

static void give(Instance *c, const Snapshot *s) {
    c->now = s->now; c->next = s->next; c->next_valid = s->next_valid;
    memcpy(c->rin, s->rin, sizeof s->rin);
    c->gear = s->gear; c->shift = s->shift; c->external = s->external;
    memcpy(c->rout, s->rout, sizeof s->rout);
    c->t = s->t; c->phase = s->phase;
}

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Snapshot *s = *state ? (Snapshot *)*state : (Snapshot *)malloc(sizeof(Snapshot));
    if (!s) return fmi2Error;
    take((Instance *)comp, s);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    if (!state) return fmi2Error;
    give((Instance *)comp, (const Snapshot *)state);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    (void)comp;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t *size) {
    (void)comp; (void)state;
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)comp;
    if (!state || size < sizeof(Snapshot)) return fmi2Error;
    memcpy(bytes, state, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    Snapshot *s;
    (void)comp;
    if (size != sizeof(Snapshot)) return fmi2Error;
    s = *state ? (Snapshot *)*state : (Snapshot *)malloc(sizeof(Snapshot));
    if (!s) return fmi2Error;
    memcpy(s, bytes, sizeof(Snapshot));
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dv[], fmi2Real dz[]) {
    (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMI 2.0 co-simulation functions */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)c; (void)vr; (void)n; (void)order; (void)value;
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real step, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (c->phase != STEPPING) {
        say(c, fmi2Error, "logStatusError", c->phase == FAILED ? "the controller has failed: reset or free it"
                                                               : "fmi2DoStep before fmi2ExitInitializationMode");
        return fmi2Error;
    }
    if (!(fabs(step - ULMLPV_H) <= 1e-9 * ULMLPV_H)) {
        char msg[200];
        snprintf(msg, sizeof msg, "communication step %.9g s: this controller was designed for and samples at "
                 "%.9g s, one sample per step", step, ULMLPV_H);
        say(c, fmi2Error, "logStatusError", msg);
        return fmi2Error;
    }
    c->t = t;
    if (!c->next_valid && evaluate(c) != fmi2OK) {
        c->phase = FAILED;
        return fmi2Error;
    }
    c->now = c->next;
    c->next_valid = 0;
    c->t = t + step;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { (void)c; return fmi2Error; }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *inst = (Instance *)c;
    if (s == fmi2LastSuccessfulTime) { *value = inst->t; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
