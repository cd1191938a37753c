/* glue.h -- the generic FMI 2.0 Co-Simulation glue of the workbench's FMUs (shared by every model).
 *
 * The style of the Modelica Association's Reference-FMUs: one model file (model.c) implements the
 * hooks below on an instance whose every Real variable lives in r[], indexed by its value reference;
 * config.h (generated from the one variable table that also generates modelDescription.xml) gives
 * the sizes, start values, the modes in which each variable may be set and the model's constants.
 * Everything the model changes in a step is in r[] (hidden slots past the declared variables hold
 * the rest), so an FMU state is the time, the mode and a copy of r[].
 */
#ifndef WB_FMU_GLUE_H
#define WB_FMU_GLUE_H

#include "fmi2Functions.h"

/* modes (bit flags: config.h's SETTABLE[] says in which modes a variable may be set) */
#define MODE_INSTANTIATED 1
#define MODE_INIT 2
#define MODE_STEP 4
#define MODE_TERMINATED 8
#define MODE_ERROR 16

typedef struct Instance {
    const fmi2CallbackFunctions* cb;
    char* name;
    int logging;
    int mode;
    double start_time;
    double time;       /* the current communication point */
    double* r;         /* every Real variable, by value reference (N_REALS) */
    void* model;       /* the model's work memory, allocated at instantiation */
    int refused;       /* set by model_do_step when it refused a step before changing anything */
    int type;          /* fmi2ModelExchange or fmi2CoSimulation */
} Instance;

/* log through the importer's logger (category "logStatusError" for errors, "logAll" otherwise) */
void glue_log(Instance* c, fmi2Status status, const char* fmt, ...);

/* hooks of model.c */
int model_instantiate(Instance* c);                    /* allocate c->model; 0 on success */
void model_free(Instance* c);
void model_reset(Instance* c);                         /* after r[] = START[] */
int model_exit_initialization(Instance* c);            /* 0 on success */
void model_changed(Instance* c, fmi2ValueReference vr); /* an input or a parameter was set */
int model_refresh(Instance* c);                        /* before outputs are read; 0 on success */
fmi2Status model_do_step(Instance* c, double t, double h); /* a refusal: fmi2Error with c->refused = 1 */
#if HAS_ME
/* Model Exchange (a model with HAS_ME 1 in config.h): N_STATES continuous states at r[VR_STATES] */
int model_derivatives(Instance* c, double* dx);        /* at c->time, r[]; 0 on success */
void model_states_changed(Instance* c);                /* after fmi2SetContinuousStates */
double model_next_event(Instance* c);                  /* the next time event after c->time, or -1 */
int model_event(Instance* c);                          /* in fmi2NewDiscreteStates: a time event's update; 0 on success */
#endif

#endif
