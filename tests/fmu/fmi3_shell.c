/* An FMI 3.0 co-simulation shell around one model (the same model.h as fmi2_shell.c): real
 * variables r[vr]. The functions a co-simulation master here does not call are stubs that
 * return fmi3Error (FMPy resolves every FMI 3.0 symbol); they are generated into stubs.h. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3PlatformTypes.h"
#include "defs.h"

typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef struct { double r[NV]; double t; void* data; } Inst;
#define R(name) (m->r[V_##name])
#include "model.h"
#include "stubs.h"

const char* fmi3GetVersion(void) { return "3.0"; }
fmi3Status fmi3SetDebugLogging(void* c, fmi3Boolean on, size_t n, const fmi3String cat[]) { return fmi3OK; }
void* fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
    fmi3Boolean vis, fmi3Boolean log, fmi3Boolean ev, fmi3Boolean early,
    const fmi3ValueReference req[], size_t nreq, void* env, void* logger, void* update) {
    if (strcmp(token, GUID) != 0) return NULL;
    Inst* m = calloc(1, sizeof(Inst));
    static const double start[NV] = START;
    memcpy(m->r, start, sizeof start);
    return m;
}
void fmi3FreeInstance(void* c) { free(c); }
fmi3Status fmi3EnterInitializationMode(void* c, fmi3Boolean td, fmi3Float64 tol, fmi3Float64 t0,
                                       fmi3Boolean sd, fmi3Float64 t1) { return fmi3OK; }
fmi3Status fmi3ExitInitializationMode(void* c) { model_init((Inst*)c); return fmi3OK; }
fmi3Status fmi3Terminate(void* c) { return fmi3OK; }
fmi3Status fmi3GetFloat64(void* c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst* m = c;
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NV) return fmi3Error; v[i] = m->r[vr[i]]; }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(void* c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Inst* m = c;
    for (size_t i = 0; i < n; i++) { if (vr[i] >= NV) return fmi3Error; m->r[vr[i]] = v[i]; }
    return fmi3OK;
}
fmi3Status fmi3DoStep(void* c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean nos, fmi3Boolean* event,
                      fmi3Boolean* terminate, fmi3Boolean* early, fmi3Float64* last) {
    Inst* m = c;
    model_step(m, t, h);
    *event = fmi3False; *terminate = fmi3False; *early = fmi3False; *last = t + h;
    return fmi3OK;
}
