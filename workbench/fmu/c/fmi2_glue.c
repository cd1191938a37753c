/* fmi2_glue.c -- the generic FMI 2.0 Co-Simulation interface of the workbench's FMUs (see glue.h).
 *
 * Every fmi2 function of the standard is exported; the Model Exchange ones work for a model with
 * HAS_ME (its continuous states and time events, config.h: model.c's model_derivatives,
 * model_event, model_next_event) and refuse with fmi2Error otherwise; the
 * input/output derivatives and directional derivatives refuse. Memory is allocated in
 * fmi2Instantiate (and fmi2GetFMUstate) through the importer's allocateMemory, never in a step.
 */
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "fmi2Functions.h"
#include "config.h"
#include "glue.h"

#define FMU_STATE_MAGIC 0x57424655 /* "WBFU" */

typedef struct {
    unsigned int magic, n;
    int mode;
    double start_time, time;
    double r[N_REALS];
} FMUState;

static void* wb_alloc(Instance* c, size_t n, size_t size) {
    return c->cb->allocateMemory(n, size);
}

static void wb_release(Instance* c, void* p) {
    if (p) c->cb->freeMemory(p);
}

void glue_log(Instance* c, fmi2Status status, const char* fmt, ...) {
    char buf[512];
    va_list ap;
    if (!c || !c->cb || !c->cb->logger) return;
    if (status == fmi2OK && !c->logging) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    c->cb->logger(c->cb->componentEnvironment, c->name, status,
                  status == fmi2Error || status == fmi2Fatal || status == fmi2Discard ? "logStatusError" : "logAll",
                  "%s", buf);
}

static int allowed(Instance* c, const char* f, int modes) {
    if (!c) return 0;
    if (c->mode & modes) return 1;
    glue_log(c, fmi2Error, "%s: not allowed in this mode (%d)", f, c->mode);
    c->mode = MODE_ERROR;
    return 0;
}

#define ANY_MODE (MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED | MODE_ERROR)

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    Instance* c = (Instance*) comp;
    (void) n; (void) cats;
    if (!c) return fmi2Error;
    c->logging = on ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions* cb, fmi2Boolean visible, fmi2Boolean logging) {
    Instance* c;
    size_t n;
    (void) resources; (void) visible;
    if (!cb || !cb->allocateMemory || !cb->freeMemory) return NULL;
    c = (Instance*) cb->allocateMemory(1, sizeof(Instance));
    if (!c) return NULL;
    c->cb = cb;
    c->type = type;
    c->logging = logging ? 1 : 0;
    n = strlen(name ? name : "") + 1;
    c->name = (char*) cb->allocateMemory(n, 1);
    if (c->name) memcpy(c->name, name ? name : "", n);
    if (type != fmi2CoSimulation && !(HAS_ME && type == fmi2ModelExchange)) {
        glue_log(c, fmi2Error, "fmi2Instantiate: %s has no %s interface", MODEL_IDENTIFIER_STR,
                 type == fmi2ModelExchange ? "Model Exchange" : "such");
        wb_release(c, c->name); cb->freeMemory(c);
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        glue_log(c, fmi2Error, "fmi2Instantiate: GUID %s is not this FMU's (%s)", guid ? guid : "(null)", MODEL_GUID);
        wb_release(c, c->name); cb->freeMemory(c);
        return NULL;
    }
    c->r = (double*) wb_alloc(c, N_REALS, sizeof(double));
    if (!c->r || !c->name) {
        wb_release(c, c->r); wb_release(c, c->name); cb->freeMemory(c);
        return NULL;
    }
    memcpy(c->r, START, sizeof(double) * N_REALS);
    c->start_time = c->time = 0.0;
    if (model_instantiate(c)) {
        glue_log(c, fmi2Error, "fmi2Instantiate: the model could not allocate its memory");
        model_free(c);
        wb_release(c, c->r); wb_release(c, c->name); cb->freeMemory(c);
        return NULL;
    }
    model_reset(c);
    c->mode = MODE_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance* c = (Instance*) comp;
    const fmi2CallbackFunctions* cb;
    if (!c) return;
    cb = c->cb;
    model_free(c);
    wb_release(c, c->r);
    wb_release(c, c->name);
    cb->freeMemory(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Instance* c = (Instance*) comp;
    (void) tolDefined; (void) tol; (void) stopDefined; (void) stop;
    if (!allowed(c, "fmi2SetupExperiment", MODE_INSTANTIATED)) return fmi2Error;
    c->start_time = c->time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2EnterInitializationMode", MODE_INSTANTIATED)) return fmi2Error;
    c->mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2ExitInitializationMode", MODE_INIT)) return fmi2Error;
    if (model_exit_initialization(c)) { c->mode = MODE_ERROR; return fmi2Error; }
    c->mode = MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2Terminate", MODE_STEP | MODE_INIT)) return fmi2Error;
    c->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2Reset", ANY_MODE)) return fmi2Error;
    memcpy(c->r, START, sizeof(double) * N_REALS);
    c->start_time = c->time = 0.0;
    model_reset(c);
    c->mode = MODE_INSTANTIATED;
    return fmi2OK;
}

/* ---- getters and setters ------------------------------------------------------------------ */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    Instance* c = (Instance*) comp;
    size_t i;
    if (!allowed(c, "fmi2GetReal", MODE_INSTANTIATED | MODE_INIT | MODE_STEP | MODE_TERMINATED)) return fmi2Error;
    if (nvr > 0 && c->mode != MODE_INSTANTIATED && model_refresh(c)) {
        glue_log(c, fmi2Error, "fmi2GetReal: the model's evaluation failed at t = %g", c->time);
        return fmi2Error;
    }
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= N_DECLARED) {
            glue_log(c, fmi2Error, "fmi2GetReal: unknown value reference %u", (unsigned) vr[i]);
            return fmi2Error;
        }
        value[i] = c->r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    Instance* c = (Instance*) comp;
    size_t i;
    if (!allowed(c, "fmi2SetReal", MODE_INSTANTIATED | MODE_INIT | MODE_STEP)) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= N_DECLARED) {
            glue_log(c, fmi2Error, "fmi2SetReal: unknown value reference %u", (unsigned) vr[i]);
            return fmi2Error;
        }
        if (!(SETTABLE[vr[i]] & c->mode)) {
            glue_log(c, fmi2Error, "fmi2SetReal: value reference %u cannot be set in this mode", (unsigned) vr[i]);
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; ++i) {
        c->r[vr[i]] = value[i];
        model_changed(c, vr[i]);
    }
    return fmi2OK;
}

static fmi2Status none(Instance* c, const char* f, size_t nvr) {
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    glue_log(c, fmi2Error, "%s: this FMU has no such variables", f);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer v[]) {
    (void) vr; (void) v; return none((Instance*) c, "fmi2GetInteger", nvr);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean v[]) {
    (void) vr; (void) v; return none((Instance*) c, "fmi2GetBoolean", nvr);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String v[]) {
    (void) vr; (void) v; return none((Instance*) c, "fmi2GetString", nvr);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer v[]) {
    (void) vr; (void) v; return none((Instance*) c, "fmi2SetInteger", nvr);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean v[]) {
    (void) vr; (void) v; return none((Instance*) c, "fmi2SetBoolean", nvr);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String v[]) {
    (void) vr; (void) v; return none((Instance*) c, "fmi2SetString", nvr);
}

/* ---- FMU state ------------------------------------------------------------------------------ */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate* state) {
    Instance* c = (Instance*) comp;
    FMUState* s;
    if (!allowed(c, "fmi2GetFMUstate", ANY_MODE)) return fmi2Error;
    s = (FMUState*) (*state ? *state : wb_alloc(c, 1, sizeof(FMUState)));
    if (!s) return fmi2Error;
    s->magic = FMU_STATE_MAGIC;
    s->n = N_REALS;
    s->mode = c->mode;
    s->start_time = c->start_time;
    s->time = c->time;
    memcpy(s->r, c->r, sizeof(double) * N_REALS);
    *state = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Instance* c = (Instance*) comp;
    const FMUState* s = (const FMUState*) state;
    if (!allowed(c, "fmi2SetFMUstate", ANY_MODE)) return fmi2Error;
    if (!s || s->magic != FMU_STATE_MAGIC || s->n != N_REALS) {
        glue_log(c, fmi2Error, "fmi2SetFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    c->mode = s->mode;
    c->start_time = s->start_time;
    c->time = s->time;
    memcpy(c->r, s->r, sizeof(double) * N_REALS);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate* state) {
    Instance* c = (Instance*) comp;
    if (!c || !state) return fmi2Error;
    wb_release(c, *state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state, size_t* size) {
    (void) comp; (void) state;
    *size = sizeof(FMUState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    Instance* c = (Instance*) comp;
    if (!c || !state || size < sizeof(FMUState)) return fmi2Error;
    memcpy(bytes, state, sizeof(FMUState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte bytes[], size_t size, fmi2FMUstate* state) {
    Instance* c = (Instance*) comp;
    FMUState tmp;
    if (!c || size != sizeof(FMUState)) return fmi2Error;
    memcpy(&tmp, bytes, sizeof(FMUState));
    if (tmp.magic != FMU_STATE_MAGIC || tmp.n != N_REALS) {
        glue_log(c, fmi2Error, "fmi2DeSerializeFMUstate: not a state of this FMU");
        return fmi2Error;
    }
    if (!*state) *state = wb_alloc(c, 1, sizeof(FMUState));
    if (!*state) return fmi2Error;
    memcpy(*state, &tmp, sizeof(FMUState));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[], fmi2Real dz[]) {
    (void) u; (void) nu; (void) z; (void) nz; (void) du; (void) dz;
    glue_log((Instance*) c, fmi2Error, "fmi2GetDirectionalDerivative: not provided");
    return fmi2Error;
}

/* ---- Model Exchange (HAS_ME: the model's continuous states and time events) ------------------- */
#define ME_MODES (MODE_STEP | MODE_INIT)
#if HAS_ME
fmi2Status fmi2EnterEventMode(fmi2Component c) { return allowed((Instance*) c, "fmi2EnterEventMode", ME_MODES) ? fmi2OK : fmi2Error; }
fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo* e) {
    Instance* c = (Instance*) comp;
    double next;
    if (!allowed(c, "fmi2NewDiscreteStates", ME_MODES)) return fmi2Error;
    if (model_event(c)) {
        glue_log(c, fmi2Error, "fmi2NewDiscreteStates: the model's update failed at t = %g", c->time);
        return fmi2Error;
    }
    next = model_next_event(c);
    e->newDiscreteStatesNeeded = fmi2False;
    e->terminateSimulation = fmi2False;
    e->nominalsOfContinuousStatesChanged = fmi2False;
    e->valuesOfContinuousStatesChanged = fmi2False;
    e->nextEventTimeDefined = next >= 0.0 ? fmi2True : fmi2False;
    e->nextEventTime = next >= 0.0 ? next : 0.0;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return allowed((Instance*) c, "fmi2EnterContinuousTimeMode", ME_MODES) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean* enter, fmi2Boolean* stop) {
    (void) a;
    if (!allowed((Instance*) c, "fmi2CompletedIntegratorStep", ME_MODES)) return fmi2Error;
    *enter = fmi2False;
    *stop = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real t) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2SetTime", ME_MODES | MODE_INSTANTIATED)) return fmi2Error;
    c->time = t;
    return fmi2OK;
}
fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t n) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2SetContinuousStates", ME_MODES)) return fmi2Error;
    if (n != N_STATES) { glue_log(c, fmi2Error, "fmi2SetContinuousStates: %u states, not %d", (unsigned) n, N_STATES); return fmi2Error; }
    memcpy(c->r + VR_STATES, x, sizeof(double) * n);
    model_states_changed(c);
    return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real d[], size_t n) {
    Instance* c = (Instance*) comp;
    if (!allowed(c, "fmi2GetDerivatives", ME_MODES)) return fmi2Error;
    if (n != N_STATES) { glue_log(c, fmi2Error, "fmi2GetDerivatives: %u states, not %d", (unsigned) n, N_STATES); return fmi2Error; }
    if (model_derivatives(c, d)) { glue_log(c, fmi2Error, "fmi2GetDerivatives: the right-hand side failed at t = %g", c->time); return fmi2Error; }
    return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { (void) e; return none((Instance*) c, "fmi2GetEventIndicators", n); }
fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t n) {
    Instance* c = (Instance*) comp;
    if (!c || n != N_STATES) return fmi2Error;
    memcpy(x, c->r + VR_STATES, sizeof(double) * n);
    return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x[], size_t n) {
    size_t i;
    if (!comp || n != N_STATES) return fmi2Error;
    for (i = 0; i < n; ++i) x[i] = 1.0;
    return fmi2OK;
}
#else
static fmi2Status no_me(fmi2Component c, const char* f) {
    glue_log((Instance*) c, fmi2Error, "%s: this FMU has no Model Exchange interface", f);
    return fmi2Error;
}
fmi2Status fmi2EnterEventMode(fmi2Component c) { return no_me(c, "fmi2EnterEventMode"); }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* e) { (void) e; return no_me(c, "fmi2NewDiscreteStates"); }
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { return no_me(c, "fmi2EnterContinuousTimeMode"); }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean a, fmi2Boolean* b, fmi2Boolean* d) {
    (void) a; (void) b; (void) d; return no_me(c, "fmi2CompletedIntegratorStep");
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { (void) t; return no_me(c, "fmi2SetTime"); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) { (void) x; (void) n; return no_me(c, "fmi2SetContinuousStates"); }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real d[], size_t n) { (void) d; (void) n; return no_me(c, "fmi2GetDerivatives"); }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real e[], size_t n) { (void) e; (void) n; return no_me(c, "fmi2GetEventIndicators"); }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) { (void) x; (void) n; return no_me(c, "fmi2GetContinuousStates"); }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void) x; (void) n; return no_me(c, "fmi2GetNominalsOfContinuousStates");
}
#endif

/* ---- Co-Simulation ---------------------------------------------------------------------------- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void) vr; (void) order; (void) value;
    if (nvr == 0) return fmi2OK;
    glue_log((Instance*) c, fmi2Error, "fmi2SetRealInputDerivatives: the inputs are held (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void) vr; (void) order; (void) value;
    if (nvr == 0) return fmi2OK;
    glue_log((Instance*) c, fmi2Error, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    Instance* c = (Instance*) comp;
    fmi2Status st;
    (void) noSetPrior;
    if (!allowed(c, "fmi2DoStep", MODE_STEP)) return fmi2Error;
    if (c->type != fmi2CoSimulation) {
        glue_log(c, fmi2Error, "fmi2DoStep: this instance is Model Exchange");
        return fmi2Error;
    }
    if (!(h > 0.0)) { /* refused: nothing changes */
        glue_log(c, fmi2Error, "fmi2DoStep: the communication step size must be > 0, got %g", h);
        return fmi2Error;
    }
    if (t - c->time > 1e-9 * (1.0 + (t > 0 ? t : -t)) || c->time - t > 1e-9 * (1.0 + (t > 0 ? t : -t))) {
        glue_log(c, fmi2Error, "fmi2DoStep: the communication point %.17g is not the FMU's time %.17g", t, c->time);
        return fmi2Error;
    }
    c->refused = 0;
    st = model_do_step(c, c->time, h);
    if (st == fmi2OK || st == fmi2Warning) c->time = t + h;
    else if ((st == fmi2Error && !c->refused) || st == fmi2Fatal) c->mode = MODE_ERROR; /* a refusal changes nothing */
    return st;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    glue_log((Instance*) c, fmi2Error, "fmi2CancelStep: the steps are synchronous");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* v) {
    (void) s; (void) v;
    glue_log((Instance*) c, fmi2Discard, "fmi2GetStatus: no asynchronous steps");
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real* v) {
    Instance* c = (Instance*) comp;
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *v = c->time; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* v) {
    (void) c; (void) s; (void) v; return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* v) {
    if (!c) return fmi2Error;
    if (s == fmi2Terminated) { *v = fmi2False; return fmi2OK; }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* v) {
    (void) c; (void) s; (void) v; return fmi2Discard;
}
