/* fmi2_glue.c -- the FMI 2.0 C API around a model written by resilient-dsc export-fmu.
 *
 * The model (model.h / model.c, generated per FMU) keeps every Real variable in r[NR] with
 * value reference = index and provides:
 *   model_defaults(m)    start values of the parameters and inputs
 *   model_initialize(m)  calculated values at the end of initialization (states from the
 *                        parameters, controllers from their first measurement)
 *   model_evaluate(m)    outputs (and state derivatives) from the current time, states, inputs
 *   model_do_step(m, h)  co-simulation only: advance the sampled controller by h
 * This file is the same for every FMU; it is part of resilient-dsc (MIT licence). */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "model.h"

typedef enum { PHASE_INSTANTIATED, PHASE_INIT, PHASE_RUNNING, PHASE_TERMINATED } Phase;

typedef struct {
    model_data m;
    fmi2CallbackFunctions cb; /* a copy: the caller's struct need not outlive the call */
    char name[128];
    int logging;
    int dirty;
    Phase phase;
} Instance;

static void log_error(Instance *c, const char *fmt, ...)
{
    char buf[512];
    char *p;
    va_list ap;
    if (!c || !c->cb.logger) {
        return;
    }
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (p = buf; *p; ++p) { /* the logger may treat the message as a format */
        if (*p == '%') {
            *p = '?';
        }
    }
    c->cb.logger(c->cb.componentEnvironment, c->name, fmi2Error, "logStatusError", buf);
}

static void refresh(Instance *c)
{
    if (c->dirty) {
        if (c->phase == PHASE_INIT) {
            model_initialize(&c->m); /* calculated values follow the parameters */
        }
        model_evaluate(&c->m);
        c->dirty = 0;
    }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n,
                               const fmi2String categories[])
{
    (void)n;
    (void)categories;
    ((Instance *)comp)->logging = on;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String guid,
                              fmi2String resourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance *c;
    (void)resourceLocation;
    (void)visible;
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) {
        return NULL;
    }
    if (functions) {
        c->cb = *functions;
    }
    snprintf(c->name, sizeof c->name, "%s", instanceName ? instanceName : "?");
    c->logging = loggingOn;
    /* MODEL_IS_CS: 0 model exchange, 1 co-simulation, 2 both (the plant of --plant) */
    if (MODEL_IS_CS != 2 && fmuType != (MODEL_IS_CS ? fmi2CoSimulation : fmi2ModelExchange)) {
        log_error(c, "this FMU is for %s only", MODEL_IS_CS ? "co-simulation" : "model exchange");
        free(c);
        return NULL;
    }
    if (!guid || strcmp(guid, MODEL_GUID) != 0) {
        log_error(c, "GUID %s does not match this FMU (%s)", guid ? guid : "NULL", MODEL_GUID);
        free(c);
        return NULL;
    }
    model_defaults(&c->m);
    c->dirty = 1;
    c->phase = PHASE_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) { free(comp); }

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *c = (Instance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    c->m.time = startTime;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    c->phase = PHASE_INIT;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    model_initialize(&c->m);
    model_evaluate(&c->m);
    c->dirty = 0;
    c->phase = PHASE_RUNNING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp)
{
    ((Instance *)comp)->phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp)
{
    Instance *c = (Instance *)comp;
    memset(&c->m, 0, sizeof c->m);
    model_defaults(&c->m);
    c->dirty = 1;
    c->phase = PHASE_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    Instance *c = (Instance *)comp;
    size_t k;
    if (nvr > 0 && (!vr || !value)) {
        return fmi2Error;
    }
    if (c->phase != PHASE_INSTANTIATED) {
        refresh(c);
    }
    for (k = 0; k < nvr; ++k) {
        if (vr[k] >= NR) {
            log_error(c, "fmi2GetReal: no Real variable has value reference %u", vr[k]);
            return fmi2Error;
        }
        value[k] = c->m.r[vr[k]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    Instance *c = (Instance *)comp;
    size_t k;
    if (nvr > 0 && (!vr || !value)) {
        return fmi2Error;
    }
    for (k = 0; k < nvr; ++k) {
        char kind;
        if (vr[k] >= NR) {
            log_error(c, "fmi2SetReal: no Real variable has value reference %u", vr[k]);
            return fmi2Error;
        }
        kind = MODEL_KIND[vr[k]];
        if (kind == 'i' || (kind == 'p' && c->phase <= PHASE_INIT)) {
            c->m.r[vr[k]] = value[k];
            c->dirty = 1;
        } else {
            log_error(c, "fmi2SetReal: value reference %u cannot be set %s", vr[k],
                      kind == 'p' ? "after initialization (a fixed parameter)"
                                  : "(it is calculated)");
            return fmi2Error;
        }
    }
    return fmi2OK;
}

#define NO_VARIABLES_OF_TYPE(TYPE, ACCESS, CONST)                                          \
    fmi2Status fmi2##ACCESS##TYPE(fmi2Component comp, const fmi2ValueReference vr[],       \
                                  size_t nvr, CONST fmi2##TYPE value[])                    \
    {                                                                                      \
        (void)vr;                                                                          \
        (void)value;                                                                       \
        if (nvr == 0) {                                                                    \
            return fmi2OK;                                                                 \
        }                                                                                  \
        log_error((Instance *)comp, "fmi2" #ACCESS #TYPE ": this FMU has Real variables only"); \
        return fmi2Error;                                                                  \
    }

NO_VARIABLES_OF_TYPE(Integer, Get, )
NO_VARIABLES_OF_TYPE(Integer, Set, const)
NO_VARIABLES_OF_TYPE(Boolean, Get, )
NO_VARIABLES_OF_TYPE(Boolean, Set, const)
NO_VARIABLES_OF_TYPE(String, Get, )
NO_VARIABLES_OF_TYPE(String, Set, const)

static fmi2Status unsupported(fmi2Component comp, const char *what)
{
    log_error((Instance *)comp, "%s is not supported by this FMU", what);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return unsupported(c, "fmi2GetFMUstate");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    (void)s;
    return unsupported(c, "fmi2SetFMUstate");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    (void)s;
    return unsupported(c, "fmi2FreeFMUstate");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    (void)s;
    (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    (void)s;
    (void)b;
    (void)n;
    return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s)
{
    (void)b;
    (void)n;
    (void)s;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[])
{
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)dv;
    (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ------------------------------------------------------------------ model exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    (void)c;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time)
{
    Instance *c = (Instance *)comp;
    c->m.time = time;
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx)
{
    Instance *c = (Instance *)comp;
    size_t k;
    if (nx != NX) {
        log_error(c, "fmi2SetContinuousStates: %u states given, the model has %u",
                  (unsigned)nx, (unsigned)NX);
        return fmi2Error;
    }
    for (k = 0; k < nx; ++k) {
        c->m.r[k] = x[k];
    }
    c->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx)
{
    Instance *c = (Instance *)comp;
    size_t k;
    if (nx != NX) {
        log_error(c, "fmi2GetDerivatives: %u derivatives asked, the model has %u",
                  (unsigned)nx, (unsigned)NX);
        return fmi2Error;
    }
    refresh(c);
    for (k = 0; k < nx; ++k) {
        dx[k] = c->m.r[NX + k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz)
{
    (void)z;
    return nz == 0 ? fmi2OK : unsupported(c, "event indicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx)
{
    Instance *c = (Instance *)comp;
    size_t k;
    if (nx != NX) {
        log_error(c, "fmi2GetContinuousStates: %u states asked, the model has %u",
                  (unsigned)nx, (unsigned)NX);
        return fmi2Error;
    }
    for (k = 0; k < nx; ++k) {
        x[k] = c->m.r[k];
    }
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    size_t k;
    (void)c;
    for (k = 0; k < nx; ++k) {
        x_nominal[k] = 1.0;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *c = (Instance *)comp;
    (void)noSetFMUStatePriorToCurrentPoint;
#if MODEL_IS_CS
    c->m.time = currentCommunicationPoint;
    if (model_do_step(&c->m, communicationStepSize) != 0) {
        if (MODEL_IS_CS == 2) {
            log_error(c, "fmi2DoStep at t = %.17g: the communication step %.17g s is not a "
                      "positive finite step", currentCommunicationPoint, communicationStepSize);
            return fmi2Error;
        }
        log_error(c,
                  "fmi2DoStep at t = %.17g: the communication step %.17g s is not a positive "
                  "multiple of the sample period Ts = %.17g s",
                  currentCommunicationPoint, communicationStepSize, model_sample_period(&c->m));
        return fmi2Error;
    }
    c->m.time = currentCommunicationPoint + communicationStepSize;
    c->dirty = 1;
    return fmi2OK;
#else
    (void)currentCommunicationPoint;
    (void)communicationStepSize;
    return unsupported(c, "fmi2DoStep (a model-exchange FMU)");
#endif
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}
