//! A minimal FMI 2.0 Co-Simulation importer in C, for the tests: it loads an FMU's binary as an
//! importer on the binary's platform does (dlopen on POSIX, LoadLibrary on Windows), resolves
//! every function of the FMI 2.0 common and Co-Simulation API, and replays inputs step by step.
//!
//! Usage:
//!   fmi_host LIBRARY GUID RESOURCE_URI STEP IN_VRS REAL_OUT_VRS BOOL_OUT_VRS
//!
//! Step k goes from t_k = k * STEP to t_{k+1}, as fmpy's simulate_fmu steps.
//!
//! The value reference lists are comma-separated, or "-" for none. Each line of standard input
//! holds one step's Real inputs, in the order of IN_VRS, as the 16 hex digits of their IEEE 754
//! bits; they are set before the step. The host writes a line for the state after
//! initialization and one after each step: the time, then the Real outputs (both as 16 hex
//! digits of bits) and the Boolean outputs (0 or 1), separated by spaces. Bits, not decimal
//! text, so that no C library's printing or parsing of numbers enters the comparison.
//!
//! Exit status: 0 when every call returned fmi2OK, 1 when a call failed (named on standard
//! error), 2 for bad arguments or input lines, 3 when the library or one of its functions
//! cannot be loaded.

#include <inttypes.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef unsigned char fmi2Byte;
typedef int fmi2Status; /* fmi2OK = 0, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending */
typedef int fmi2Type;   /* fmi2ModelExchange = 0, fmi2CoSimulation = 1 */

typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef void (*AnyFunction)(void);

/* Every function an FMI 2.0 Co-Simulation FMU must export: an importer that resolves them all
 * when it loads the library fails on the first one missing. */
static const char *const FUNCTIONS[] = {
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
    "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal", "fmi2GetInteger",
    "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
    "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep", "fmi2GetStatus",
    "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
};
#define N_FUNCTIONS (sizeof FUNCTIONS / sizeof FUNCTIONS[0])

/* The resolved function named `name`, from `fn` in the order of FUNCTIONS. */
static AnyFunction function(AnyFunction *fn, const char *name) {
    size_t i;
    for (i = 0; i < N_FUNCTIONS; i++)
        if (strcmp(FUNCTIONS[i], name) == 0)
            return fn[i];
    fprintf(stderr, "fmi_host: %s is not in the list of functions\n", name);
    exit(3);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] status %d, %s: ", instance ? instance : "?", status,
            category ? category : "?");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static int parse_vrs(const char *text, fmi2ValueReference **out, size_t *n) {
    size_t cap = 1;
    const char *p;
    char *end;
    *n = 0;
    if (strcmp(text, "-") == 0) {
        *out = NULL;
        return 1;
    }
    for (p = text; *p; p++)
        cap += *p == ',';
    *out = calloc(cap, sizeof **out);
    if (!*out)
        return 0;
    p = text;
    for (;;) {
        unsigned long v = strtoul(p, &end, 10);
        if (end == p)
            return 0;
        (*out)[(*n)++] = (fmi2ValueReference)v;
        if (*end == '\0')
            return 1;
        if (*end != ',')
            return 0;
        p = end + 1;
    }
}

static uint64_t bits_of(double v) {
    uint64_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static double of_bits(uint64_t b) {
    double v;
    memcpy(&v, &b, sizeof v);
    return v;
}

typedef fmi2String (*GetTypesPlatform)(void);
typedef fmi2Component (*Instantiate)(fmi2String, fmi2Type, fmi2String, fmi2String,
                                     const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean);
typedef void (*FreeInstance)(fmi2Component);
typedef fmi2Status (*SetupExperiment)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
                                      fmi2Real);
typedef fmi2Status (*Plain)(fmi2Component);
typedef fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *);
typedef fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *);
typedef fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference *, size_t, fmi2Boolean *);
typedef fmi2Status (*DoStep)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

#define CHECK(call, name)                                                                      \
    do {                                                                                       \
        fmi2Status s_ = (call);                                                                \
        if (s_ != 0) {                                                                         \
            fprintf(stderr, "fmi_host: %s returned status %d\n", name, s_);                    \
            return 1;                                                                          \
        }                                                                                      \
    } while (0)

static int write_state(fmi2Real t, GetReal get_real, GetBoolean get_boolean, fmi2Component c,
                       const fmi2ValueReference *real_out, size_t n_real,
                       const fmi2ValueReference *bool_out, size_t n_bool, fmi2Real *reals,
                       fmi2Boolean *bools) {
    size_t i;
    if (n_real)
        CHECK(get_real(c, real_out, n_real, reals), "fmi2GetReal");
    if (n_bool)
        CHECK(get_boolean(c, bool_out, n_bool, bools), "fmi2GetBoolean");
    printf("%016" PRIx64, bits_of(t));
    for (i = 0; i < n_real; i++)
        printf(" %016" PRIx64, bits_of(reals[i]));
    for (i = 0; i < n_bool; i++)
        printf(" %d", bools[i] ? 1 : 0);
    putchar('\n');
    return 0;
}

int main(int argc, char **argv) {
    AnyFunction fn[N_FUNCTIONS];
    fmi2ValueReference *in_vrs, *real_out, *bool_out;
    size_t n_in, n_real, n_bool, i;
    unsigned long n_steps = 0;
    fmi2Real step, t = 0.0, next, *inputs, *reals;
    fmi2Boolean *bools;
    fmi2CallbackFunctions callbacks;
    fmi2Component c;
    char line[8192];
    const char *version;
#ifdef _WIN32
    HMODULE lib;
#else
    void *lib;
#endif

    if (argc != 8) {
        fprintf(stderr, "usage: fmi_host LIBRARY GUID RESOURCE_URI STEP IN_VRS REAL_OUT_VRS "
                        "BOOL_OUT_VRS\n");
        return 2;
    }
    step = strtod(argv[4], NULL);
    if (!(step > 0.0) || !parse_vrs(argv[5], &in_vrs, &n_in) ||
        !parse_vrs(argv[6], &real_out, &n_real) || !parse_vrs(argv[7], &bool_out, &n_bool)) {
        fprintf(stderr, "fmi_host: bad step size or value reference list\n");
        return 2;
    }
#ifdef _WIN32
    lib = LoadLibraryA(argv[1]);
    if (!lib) {
        fprintf(stderr, "fmi_host: cannot load %s (error %lu)\n", argv[1], GetLastError());
        return 3;
    }
#else
    lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi_host: cannot load %s: %s\n", argv[1], dlerror());
        return 3;
    }
#endif
    for (i = 0; i < N_FUNCTIONS; i++) {
#ifdef _WIN32
        fn[i] = (AnyFunction)GetProcAddress(lib, FUNCTIONS[i]);
#else
        *(void **)&fn[i] = dlsym(lib, FUNCTIONS[i]);
#endif
        if (!fn[i]) {
            fprintf(stderr, "fmi_host: %s does not export %s\n", argv[1], FUNCTIONS[i]);
            return 3;
        }
    }
    GetTypesPlatform get_types_platform = (GetTypesPlatform)function(fn, "fmi2GetTypesPlatform");
    GetTypesPlatform get_version = (GetTypesPlatform)function(fn, "fmi2GetVersion");
    Instantiate instantiate = (Instantiate)function(fn, "fmi2Instantiate");
    FreeInstance free_instance = (FreeInstance)function(fn, "fmi2FreeInstance");
    SetupExperiment setup_experiment = (SetupExperiment)function(fn, "fmi2SetupExperiment");
    Plain enter_init = (Plain)function(fn, "fmi2EnterInitializationMode");
    Plain exit_init = (Plain)function(fn, "fmi2ExitInitializationMode");
    Plain terminate = (Plain)function(fn, "fmi2Terminate");
    GetReal get_real = (GetReal)function(fn, "fmi2GetReal");
    GetBoolean get_boolean = (GetBoolean)function(fn, "fmi2GetBoolean");
    SetReal set_real = (SetReal)function(fn, "fmi2SetReal");
    DoStep do_step = (DoStep)function(fn, "fmi2DoStep");

    version = get_version();
    if (strcmp(version, "2.0") != 0 || strcmp(get_types_platform(), "default") != 0) {
        fprintf(stderr, "fmi_host: version %s, types platform %s\n", version,
                get_types_platform());
        return 1;
    }
    callbacks.logger = logger;
    callbacks.allocateMemory = calloc;
    callbacks.freeMemory = free;
    callbacks.stepFinished = NULL;
    callbacks.componentEnvironment = NULL;
    c = instantiate("host", 1, argv[2], argv[3], &callbacks, 0, 0);
    if (!c) {
        fprintf(stderr, "fmi_host: fmi2Instantiate failed\n");
        return 1;
    }
    inputs = calloc(n_in + 1, sizeof *inputs);
    reals = calloc(n_real + 1, sizeof *reals);
    bools = calloc(n_bool + 1, sizeof *bools);
    if (!inputs || !reals || !bools)
        return 1;
    CHECK(setup_experiment(c, 0, 0.0, 0.0, 0, 0.0), "fmi2SetupExperiment");
    CHECK(enter_init(c), "fmi2EnterInitializationMode");
    CHECK(exit_init(c), "fmi2ExitInitializationMode");
    if (write_state(t, get_real, get_boolean, c, real_out, n_real, bool_out, n_bool, reals, bools))
        return 1;
    while (fgets(line, sizeof line, stdin)) {
        char *p = line, *end;
        for (i = 0; i < n_in; i++) {
            uint64_t b = strtoull(p, &end, 16);
            if (end == p) {
                fprintf(stderr, "fmi_host: an input line with fewer than %zu values\n", n_in);
                return 2;
            }
            inputs[i] = of_bits(b);
            p = end;
        }
        if (n_in)
            CHECK(set_real(c, in_vrs, n_in, inputs), "fmi2SetReal");
        /* The communication points t_k = k * STEP and the step sizes t_{k+1} - t_k, as fmpy
         * computes them, so that the results compare with the references bit for bit. */
        n_steps++;
        next = (fmi2Real)n_steps * step;
        CHECK(do_step(c, t, next - t, 1), "fmi2DoStep");
        t = next;
        if (write_state(t, get_real, get_boolean, c, real_out, n_real, bool_out, n_bool, reals,
                        bools))
            return 1;
    }
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    return 0;
}
