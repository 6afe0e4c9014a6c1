//! The FMI 2.0 C entry points: the project's only `unsafe` code.
//!
//! Every function checks its pointers and converts its arguments, then runs the safe
//! [`Instance`] under `catch_unwind`, so that no panic reaches the importer; the instance checks
//! the allowed states and makes Error sticky. One library serves every model: `fmi2Instantiate`
//! picks the model by its GUID. Nothing is global: each instance owns all its data.
//!
//! The safety contract of every `unsafe extern "C"` function here is the FMI 2.0 standard's:
//! pointers are NULL or valid for the lengths given, and `c` comes from `fmi2Instantiate`.

#![allow(non_snake_case, clippy::missing_safety_doc)]

use crate::instance::{fail, Call, Failure, FmuState, Instance, Log, Status};
use crate::uri::resource_dir;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// fmi2Component.
pub type Component = *mut c_void;

/// fmi2CallbackLogger: a printf-like function.
pub type LoggerFn =
    unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

/// fmi2CallbackFunctions.
#[repr(C)]
pub struct CallbackFunctions {
    /// fmi2CallbackLogger (may be NULL: messages are then dropped).
    pub logger: Option<LoggerFn>,
    /// fmi2CallbackAllocateMemory (never used: canNotUseMemoryManagementFunctions).
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    /// fmi2CallbackFreeMemory (never used).
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    /// fmi2StepFinished (never used: steps are synchronous).
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    /// fmi2ComponentEnvironment, passed back to the logger.
    pub component_environment: *mut c_void,
}

/// A copy of the importer's logger callback and environment.
struct CLogger {
    logger: Option<LoggerFn>,
    env: *mut c_void,
}

fn c_string(s: &str) -> CString {
    // Interior NULs cannot cross into C; they become spaces.
    CString::new(s.replace('\0', " ")).unwrap_or_default()
}

impl Log for CLogger {
    fn log(&self, instance: &str, status: Status, category: &str, message: &str) {
        let Some(logger) = self.logger else { return };
        let (name, cat, msg) = (c_string(instance), c_string(category), c_string(message));
        // SAFETY: the importer gave this logger for the instance's lifetime; every string is a
        // NUL-terminated buffer that outlives the call, and the message is passed as the single
        // argument of a "%s" format so that a '%' in it is never interpreted.
        unsafe {
            logger(
                self.env,
                name.as_ptr(),
                status as c_int,
                cat.as_ptr(),
                c"%s".as_ptr(),
                msg.as_ptr(),
            );
        }
    }
}

/// What an fmi2Component points to.
struct Slave {
    inst: Instance,
    /// fmi2GetString's results, valid until the next call.
    strings: Vec<CString>,
    string_ptrs: Vec<*const c_char>,
}

/// A slice from a C array, or None for a NULL pointer with a non-zero length.
///
/// # Safety
/// `p` must be NULL or valid for reads of `n` elements during `'a`.
unsafe fn slice<'a, T>(p: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: p is non-NULL and valid for n elements (the caller's contract).
        Some(unsafe { std::slice::from_raw_parts(p, n) })
    }
}

/// A mutable slice from a C array, or None for a NULL pointer with a non-zero length.
///
/// # Safety
/// `p` must be NULL or valid for writes of `n` elements during `'a`, and not aliased.
unsafe fn slice_mut<'a, T>(p: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if p.is_null() {
        None
    } else {
        // SAFETY: p is non-NULL, valid for n elements and unaliased (the caller's contract).
        Some(unsafe { std::slice::from_raw_parts_mut(p, n) })
    }
}

/// A copied string from a C string (lossy for non-UTF-8 bytes), None for NULL.
///
/// # Safety
/// `p` must be NULL or a NUL-terminated string.
unsafe fn string(p: *const c_char) -> Option<String> {
    if p.is_null() {
        None
    } else {
        // SAFETY: p is a NUL-terminated string (the caller's contract).
        Some(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
    }
}

fn null(what: &str) -> Failure {
    Failure {
        status: Status::Error,
        message: format!("{what} is NULL"),
    }
}

/// Runs `f` on the instance behind `c` under `catch_unwind`.
///
/// # Safety
/// `c` must be NULL or a pointer returned by `fmi2Instantiate` and not yet freed.
unsafe fn entry(c: Component, fname: &str, f: impl FnOnce(&mut Slave) -> Status) -> c_int {
    // SAFETY: c is NULL or a live Slave from fmi2Instantiate (the caller's contract); the
    // importer does not call into one instance from two threads at once (FMI 2.0, 2.1.2).
    let Some(s) = (unsafe { (c as *mut Slave).as_mut() }) else {
        return Status::Error as c_int;
    };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *s))) {
        Ok(status) => status as c_int,
        Err(_) => {
            let e = Failure {
                status: Status::Error,
                message: "internal error: the instance must be reset".into(),
            };
            catch_unwind(AssertUnwindSafe(|| s.inst.failed(fname, e))).unwrap_or(Status::Fatal)
                as c_int
        }
    }
}

/// fmi2GetTypesPlatform.
#[no_mangle]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

/// fmi2GetVersion.
#[no_mangle]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

/// fmi2Instantiate: NULL on failure (logged when a logger was given).
#[no_mangle]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    guid: *const c_char,
    resource_location: *const c_char,
    functions: *const CallbackFunctions,
    _visible: c_int,
    logging_on: c_int,
) -> Component {
    let made = catch_unwind(AssertUnwindSafe(|| {
        // SAFETY: functions is NULL or points to a callbacks struct valid during this call;
        // the fields are copied, not kept.
        let cb = unsafe { functions.as_ref() };
        let logger = CLogger {
            logger: cb.and_then(|f| f.logger),
            env: cb.map_or(std::ptr::null_mut(), |f| f.component_environment),
        };
        // SAFETY: the strings are NULL or NUL-terminated (FMI 2.0); they are copied.
        let (name, guid, uri) = unsafe {
            (
                string(instance_name),
                string(guid),
                string(resource_location),
            )
        };
        let name = match name {
            Some(n) if !n.is_empty() => n,
            _ => {
                logger.log(
                    "",
                    Status::Error,
                    "logStatusError",
                    "fmi2Instantiate: missing instance name",
                );
                return std::ptr::null_mut();
            }
        };
        if fmu_type != 1 {
            logger.log(
                &name,
                Status::Error,
                "logStatusError",
                "fmi2Instantiate: only fmi2CoSimulation is supported",
            );
            return std::ptr::null_mut();
        }
        let Some(guid) = guid else {
            logger.log(
                &name,
                Status::Error,
                "logStatusError",
                "fmi2Instantiate: the GUID is NULL",
            );
            return std::ptr::null_mut();
        };
        let resources = match uri.as_deref().map(resource_dir) {
            None => None,
            Some(Ok(dir)) if dir.is_dir() => Some(dir),
            Some(Ok(dir)) => {
                let msg = format!(
                    "fmi2Instantiate: the resource location {:?} names no directory ({}); using the built-in configuration",
                    uri.as_deref().unwrap_or(""),
                    dir.display()
                );
                logger.log(&name, Status::Warning, "logStatusWarning", &msg);
                None
            }
            Some(Err(e)) => {
                let msg = format!("fmi2Instantiate: {e}; using the built-in configuration");
                logger.log(&name, Status::Warning, "logStatusWarning", &msg);
                None
            }
        };
        match Instance::new(&name, &guid, resources, Box::new(logger), logging_on != 0) {
            Ok(inst) => Box::into_raw(Box::new(Slave {
                inst,
                strings: Vec::new(),
                string_ptrs: Vec::new(),
            })) as Component,
            Err(_) => std::ptr::null_mut(),
        }
    }));
    made.unwrap_or(std::ptr::null_mut())
}

/// fmi2FreeInstance.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeInstance(c: Component) {
    if c.is_null() {
        return;
    }
    // SAFETY: c came from Box::into_raw in fmi2Instantiate and is freed once (FMI 2.0).
    let slave = unsafe { Box::from_raw(c as *mut Slave) };
    let _ = catch_unwind(AssertUnwindSafe(move || drop(slave)));
}

/// fmi2SetDebugLogging.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Component,
    logging_on: c_int,
    n: usize,
    categories: *const *const c_char,
) -> c_int {
    // SAFETY: see entry; categories is NULL or n valid string pointers.
    unsafe {
        entry(c, "fmi2SetDebugLogging", |s| {
            s.inst
                .call("fmi2SetDebugLogging", Call::SetDebugLogging, |i| {
                    let ptrs = slice(categories, n).ok_or_else(|| null("categories[]"))?;
                    let mut names = Vec::with_capacity(n);
                    for p in ptrs {
                        names.push(string(*p).ok_or_else(|| null("a category"))?);
                    }
                    i.set_debug_logging(logging_on != 0, &names)
                })
        })
    }
}

/// fmi2SetupExperiment.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Component,
    _tol_defined: c_int,
    _tol: f64,
    start: f64,
    stop_defined: c_int,
    stop: f64,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2SetupExperiment", |s| {
            s.inst
                .call("fmi2SetupExperiment", Call::SetupExperiment, |i| {
                    i.setup_experiment(start, (stop_defined != 0).then_some(stop))
                })
        })
    }
}

/// fmi2EnterInitializationMode.
#[no_mangle]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Component) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2EnterInitializationMode", |s| {
            s.inst.call(
                "fmi2EnterInitializationMode",
                Call::EnterInitializationMode,
                |i| i.enter_initialization_mode(),
            )
        })
    }
}

/// fmi2ExitInitializationMode.
#[no_mangle]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Component) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2ExitInitializationMode", |s| {
            s.inst.call(
                "fmi2ExitInitializationMode",
                Call::ExitInitializationMode,
                |i| i.exit_initialization_mode(),
            )
        })
    }
}

/// fmi2Terminate.
#[no_mangle]
pub unsafe extern "C" fn fmi2Terminate(c: Component) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2Terminate", |s| {
            s.inst
                .call("fmi2Terminate", Call::Terminate, |i| i.terminate())
        })
    }
}

/// fmi2Reset.
#[no_mangle]
pub unsafe extern "C" fn fmi2Reset(c: Component) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2Reset", |s| {
            s.inst.call("fmi2Reset", Call::Reset, |i| i.reset())
        })
    }
}

macro_rules! getter {
    ($fname:ident, $t:ty, $method:ident) => {
        #[doc = concat!(stringify!($fname), ".")]
        #[no_mangle]
        pub unsafe extern "C" fn $fname(
            c: Component,
            vr: *const u32,
            nvr: usize,
            value: *mut $t,
        ) -> c_int {
            // SAFETY: see entry; vr and value are NULL or valid for nvr elements.
            unsafe {
                entry(c, stringify!($fname), |s| {
                    s.inst.call(stringify!($fname), Call::Get, |i| {
                        let vrs = slice(vr, nvr).ok_or_else(|| null("vr[]"))?;
                        let out = slice_mut(value, nvr).ok_or_else(|| null("value[]"))?;
                        i.$method(vrs, out)
                    })
                })
            }
        }
    };
}

macro_rules! setter {
    ($fname:ident, $t:ty, $method:ident, $call:expr) => {
        #[doc = concat!(stringify!($fname), ".")]
        #[no_mangle]
        pub unsafe extern "C" fn $fname(
            c: Component,
            vr: *const u32,
            nvr: usize,
            value: *const $t,
        ) -> c_int {
            // SAFETY: see entry; vr and value are NULL or valid for nvr elements.
            unsafe {
                entry(c, stringify!($fname), |s| {
                    s.inst.call(stringify!($fname), $call, |i| {
                        let vrs = slice(vr, nvr).ok_or_else(|| null("vr[]"))?;
                        let vals = slice(value, nvr).ok_or_else(|| null("value[]"))?;
                        i.$method(vrs, vals)
                    })
                })
            }
        }
    };
}

getter!(fmi2GetReal, f64, get_real);
getter!(fmi2GetInteger, c_int, get_integer);
setter!(fmi2SetReal, f64, set_real, Call::SetReal);
setter!(fmi2SetInteger, c_int, set_integer, Call::SetOther);

/// fmi2GetBoolean (fmi2Boolean is a C int).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut c_int,
) -> c_int {
    // SAFETY: see entry; vr and value are NULL or valid for nvr elements.
    unsafe {
        entry(c, "fmi2GetBoolean", |s| {
            s.inst.call("fmi2GetBoolean", Call::Get, |i| {
                let vrs = slice(vr, nvr).ok_or_else(|| null("vr[]"))?;
                let out = slice_mut(value, nvr).ok_or_else(|| null("value[]"))?;
                let mut b = vec![false; nvr];
                let st = i.get_boolean(vrs, &mut b)?;
                for (o, v) in out.iter_mut().zip(b) {
                    *o = c_int::from(v);
                }
                Ok(st)
            })
        })
    }
}

/// fmi2SetBoolean (any non-zero int is true).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const c_int,
) -> c_int {
    // SAFETY: see entry; vr and value are NULL or valid for nvr elements.
    unsafe {
        entry(c, "fmi2SetBoolean", |s| {
            s.inst.call("fmi2SetBoolean", Call::SetOther, |i| {
                let vrs = slice(vr, nvr).ok_or_else(|| null("vr[]"))?;
                let vals: Vec<bool> = slice(value, nvr)
                    .ok_or_else(|| null("value[]"))?
                    .iter()
                    .map(|v| *v != 0)
                    .collect();
                i.set_boolean(vrs, &vals)
            })
        })
    }
}

/// fmi2GetString: the strings stay valid until the next call on this instance.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetString(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *mut *const c_char,
) -> c_int {
    // SAFETY: see entry; vr and value are NULL or valid for nvr elements.
    unsafe {
        entry(c, "fmi2GetString", |s| {
            let mut got = Vec::new();
            let st = s.inst.call("fmi2GetString", Call::Get, |i| {
                let vrs = slice(vr, nvr).ok_or_else(|| null("vr[]"))?;
                if slice_mut(value, nvr).is_none() {
                    return Err(null("value[]"));
                }
                i.get_string(vrs, &mut got)
            });
            if st <= Status::Warning {
                s.strings = got.iter().map(|g| c_string(g)).collect();
                s.string_ptrs = s.strings.iter().map(|g| g.as_ptr()).collect();
                if let Some(out) = slice_mut(value, nvr) {
                    out.copy_from_slice(&s.string_ptrs);
                }
            }
            st
        })
    }
}

/// fmi2SetString (the strings are copied).
#[no_mangle]
pub unsafe extern "C" fn fmi2SetString(
    c: Component,
    vr: *const u32,
    nvr: usize,
    value: *const *const c_char,
) -> c_int {
    // SAFETY: see entry; vr and value are NULL or valid for nvr elements, each string
    // NULL or NUL-terminated.
    unsafe {
        entry(c, "fmi2SetString", |s| {
            s.inst.call("fmi2SetString", Call::SetOther, |i| {
                let vrs = slice(vr, nvr).ok_or_else(|| null("vr[]"))?;
                let mut vals = Vec::with_capacity(nvr);
                for p in slice(value, nvr).ok_or_else(|| null("value[]"))? {
                    vals.push(string(*p).ok_or_else(|| null("a string value"))?);
                }
                i.set_string(vrs, &vals)
            })
        })
    }
}

/// Stores `state` at `*out`, reusing a state already there.
///
/// # Safety
/// `*out` must be NULL or a state made by this library and not freed.
unsafe fn put_state(out: &mut *mut c_void, state: FmuState) {
    if out.is_null() {
        *out = Box::into_raw(Box::new(state)) as *mut c_void;
    } else {
        // SAFETY: *out is a live FmuState from Box::into_raw (the caller's contract).
        unsafe { *(*out as *mut FmuState) = state };
    }
}

/// fmi2GetFMUstate (reuses `*state` when it is not NULL).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetFMUstate(c: Component, state: *mut *mut c_void) -> c_int {
    // SAFETY: see entry; state is NULL or a valid slot holding NULL or one of our states.
    unsafe {
        entry(c, "fmi2GetFMUstate", |s| {
            s.inst.call("fmi2GetFMUstate", Call::FmuState, |i| {
                let slot = state.as_mut().ok_or_else(|| null("FMUstate"))?;
                put_state(slot, i.save()?);
                Ok(Status::Ok)
            })
        })
    }
}

/// fmi2SetFMUstate.
#[no_mangle]
pub unsafe extern "C" fn fmi2SetFMUstate(c: Component, state: *mut c_void) -> c_int {
    // SAFETY: see entry; state is NULL or one of our live states.
    unsafe {
        entry(c, "fmi2SetFMUstate", |s| {
            s.inst.call("fmi2SetFMUstate", Call::FmuState, |i| {
                let st = (state as *const FmuState)
                    .as_ref()
                    .ok_or_else(|| null("FMUstate"))?;
                i.restore(st)
            })
        })
    }
}

/// fmi2FreeFMUstate.
#[no_mangle]
pub unsafe extern "C" fn fmi2FreeFMUstate(c: Component, state: *mut *mut c_void) -> c_int {
    // SAFETY: see entry; state is NULL or a slot holding NULL or one of our live states.
    unsafe {
        entry(c, "fmi2FreeFMUstate", |s| {
            s.inst.call("fmi2FreeFMUstate", Call::FmuState, |_| {
                let slot = state.as_mut().ok_or_else(|| null("FMUstate"))?;
                if !slot.is_null() {
                    drop(Box::from_raw(*slot as *mut FmuState));
                    *slot = std::ptr::null_mut();
                }
                Ok(Status::Ok)
            })
        })
    }
}

/// fmi2SerializedFMUstateSize.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: Component,
    state: *mut c_void,
    size: *mut usize,
) -> c_int {
    // SAFETY: see entry; state is NULL or one of our live states, size NULL or writable.
    unsafe {
        entry(c, "fmi2SerializedFMUstateSize", |s| {
            s.inst
                .call("fmi2SerializedFMUstateSize", Call::FmuState, |i| {
                    let st = (state as *const FmuState)
                        .as_ref()
                        .ok_or_else(|| null("FMUstate"))?;
                    let size = size.as_mut().ok_or_else(|| null("size"))?;
                    *size = i.serialize(st)?.len();
                    Ok(Status::Ok)
                })
        })
    }
}

/// fmi2SerializeFMUstate.
#[no_mangle]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: Component,
    state: *mut c_void,
    out: *mut c_char,
    size: usize,
) -> c_int {
    // SAFETY: see entry; state is NULL or one of our live states, out NULL or writable for
    // size bytes.
    unsafe {
        entry(c, "fmi2SerializeFMUstate", |s| {
            s.inst.call("fmi2SerializeFMUstate", Call::FmuState, |i| {
                let st = (state as *const FmuState)
                    .as_ref()
                    .ok_or_else(|| null("FMUstate"))?;
                let bytes = i.serialize(st)?;
                if size != bytes.len() {
                    return fail(format!(
                        "size is {size} but the serialized state has {} bytes",
                        bytes.len()
                    ));
                }
                let buf = slice_mut(out as *mut u8, size).ok_or_else(|| null("serializedState"))?;
                buf.copy_from_slice(&bytes);
                Ok(Status::Ok)
            })
        })
    }
}

/// fmi2DeSerializeFMUstate.
#[no_mangle]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: Component,
    bytes: *const c_char,
    size: usize,
    state: *mut *mut c_void,
) -> c_int {
    // SAFETY: see entry; bytes NULL or readable for size bytes; state a slot holding NULL or
    // one of our live states.
    unsafe {
        entry(c, "fmi2DeSerializeFMUstate", |s| {
            s.inst.call("fmi2DeSerializeFMUstate", Call::FmuState, |i| {
                let data =
                    slice(bytes as *const u8, size).ok_or_else(|| null("serializedState"))?;
                let slot = state.as_mut().ok_or_else(|| null("FMUstate"))?;
                put_state(slot, i.deserialize(data)?);
                Ok(Status::Ok)
            })
        })
    }
}

/// fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative="false").
#[no_mangle]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: Component,
    _u: *const u32,
    _nu: usize,
    _k: *const u32,
    _nk: usize,
    _dk: *const f64,
    _du: *mut f64,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2GetDirectionalDerivative", |s| {
            s.inst.call(
                "fmi2GetDirectionalDerivative",
                Call::DirectionalDerivative,
                |_| fail("directional derivatives are not provided"),
            )
        })
    }
}

/// fmi2SetRealInputDerivatives: not supported (canInterpolateInputs="false").
#[no_mangle]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: Component,
    _vr: *const u32,
    _n: usize,
    _order: *const c_int,
    _v: *const f64,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2SetRealInputDerivatives", |s| {
            s.inst.call(
                "fmi2SetRealInputDerivatives",
                Call::SetRealInputDerivatives,
                |_| fail("this model cannot interpolate inputs"),
            )
        })
    }
}

/// fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder="0").
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: Component,
    _vr: *const u32,
    _n: usize,
    _order: *const c_int,
    _v: *mut f64,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2GetRealOutputDerivatives", |s| {
            s.inst.call(
                "fmi2GetRealOutputDerivatives",
                Call::GetRealOutputDerivatives,
                |_| fail("this model cannot compute output derivatives"),
            )
        })
    }
}

/// fmi2DoStep.
#[no_mangle]
pub unsafe extern "C" fn fmi2DoStep(
    c: Component,
    current: f64,
    h: f64,
    _no_set_prior: c_int,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2DoStep", |s| {
            s.inst
                .call("fmi2DoStep", Call::DoStep, |i| i.do_step(current, h))
        })
    }
}

/// fmi2CancelStep: steps never run asynchronously, so there is nothing to cancel.
#[no_mangle]
pub unsafe extern "C" fn fmi2CancelStep(c: Component) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2CancelStep", |s| {
            s.inst.call("fmi2CancelStep", Call::CancelStep, |_| {
                fail("no step is pending")
            })
        })
    }
}

const LAST_SUCCESSFUL_TIME: c_int = 2;
const TERMINATED: c_int = 3;

fn no_status<T>(kind: c_int) -> Result<T, Failure> {
    Err(Failure {
        status: Status::Discard,
        message: format!("status kind {kind} is not available: fmi2DoStep never returns fmi2Pending or fmi2Discard"),
    })
}

/// fmi2GetStatus.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStatus(c: Component, kind: c_int, _value: *mut c_int) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2GetStatus", |s| {
            s.inst
                .call("fmi2GetStatus", Call::GetStatus, |_| no_status(kind))
        })
    }
}

/// fmi2GetRealStatus: fmi2LastSuccessfulTime.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetRealStatus(c: Component, kind: c_int, value: *mut f64) -> c_int {
    // SAFETY: see entry; value NULL or writable.
    unsafe {
        entry(c, "fmi2GetRealStatus", |s| {
            s.inst.call("fmi2GetRealStatus", Call::GetStatus, |i| {
                if kind != LAST_SUCCESSFUL_TIME {
                    return no_status(kind);
                }
                *value.as_mut().ok_or_else(|| null("value"))? = i.last_successful_time();
                Ok(Status::Ok)
            })
        })
    }
}

/// fmi2GetIntegerStatus.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: Component,
    kind: c_int,
    _value: *mut c_int,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2GetIntegerStatus", |s| {
            s.inst
                .call("fmi2GetIntegerStatus", Call::GetStatus, |_| no_status(kind))
        })
    }
}

/// fmi2GetBooleanStatus: fmi2Terminated (always false: the FMU never asks to stop).
#[no_mangle]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: Component,
    kind: c_int,
    value: *mut c_int,
) -> c_int {
    // SAFETY: see entry; value NULL or writable.
    unsafe {
        entry(c, "fmi2GetBooleanStatus", |s| {
            s.inst.call("fmi2GetBooleanStatus", Call::GetStatus, |_| {
                if kind != TERMINATED {
                    return no_status(kind);
                }
                *value.as_mut().ok_or_else(|| null("value"))? = 0;
                Ok(Status::Ok)
            })
        })
    }
}

/// fmi2GetStringStatus.
#[no_mangle]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: Component,
    kind: c_int,
    _value: *mut *const c_char,
) -> c_int {
    // SAFETY: see entry.
    unsafe {
        entry(c, "fmi2GetStringStatus", |s| {
            s.inst
                .call("fmi2GetStringStatus", Call::GetStatus, |_| no_status(kind))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instance::specs;

    fn instantiate(guid: &str, functions: *const CallbackFunctions) -> Component {
        let guid = CString::new(guid).unwrap();
        // SAFETY: every pointer is NULL or a live NUL-terminated string.
        unsafe {
            fmi2Instantiate(
                c"test".as_ptr(),
                1,
                guid.as_ptr(),
                std::ptr::null(),
                functions,
                0,
                0,
            )
        }
    }

    #[test]
    fn null_callbacks_work_and_misuse_returns_error() {
        let guid = specs()[0].guid.clone();
        let c = instantiate(&guid, std::ptr::null());
        assert!(!c.is_null());
        // SAFETY: c is a live instance; the arrays are valid for the lengths given.
        unsafe {
            assert_eq!(fmi2DoStep(c, 0.0, 0.02, 0), Status::Error as c_int);
            assert_eq!(fmi2Reset(c), Status::Ok as c_int);
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), 0);
            assert_eq!(fmi2EnterInitializationMode(c), 0);
            assert_eq!(fmi2ExitInitializationMode(c), 0);
            assert_eq!(fmi2DoStep(c, 0.0, 0.02, 0), 0);
            let mut out = [0.0f64; 1];
            assert_eq!(
                fmi2GetReal(c, std::ptr::null(), 1, out.as_mut_ptr()),
                Status::Error as c_int
            );
            let vr = [0u32];
            let mut b = [7 as c_int];
            assert_eq!(fmi2Reset(c), 0);
            assert_eq!(fmi2EnterInitializationMode(c), 0);
            assert_eq!(
                fmi2GetBoolean(c, vr.as_ptr(), 1, b.as_mut_ptr()),
                Status::Error as c_int
            );
            assert_eq!(
                b[0], 7,
                "a failed call writes nothing for a mistyped reference"
            );
            fmi2FreeInstance(c);
            assert_eq!(
                fmi2DoStep(std::ptr::null_mut(), 0.0, 0.02, 0),
                Status::Error as c_int
            );
        }
    }

    #[test]
    fn wrong_guid_gives_null() {
        let functions = CallbackFunctions {
            logger: None,
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: std::ptr::null_mut(),
        };
        assert!(instantiate("{not-ours}", &functions).is_null());
    }

    #[test]
    fn fmu_state_round_trips_through_the_c_functions() {
        let c = instantiate(&specs()[0].guid, std::ptr::null());
        // SAFETY: c is a live instance; every pointer is valid for the lengths given.
        unsafe {
            assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), 0);
            assert_eq!(fmi2EnterInitializationMode(c), 0);
            assert_eq!(fmi2ExitInitializationMode(c), 0);
            let mut state: *mut c_void = std::ptr::null_mut();
            assert_eq!(fmi2GetFMUstate(c, &mut state), 0);
            let mut size = 0usize;
            assert_eq!(fmi2SerializedFMUstateSize(c, state, &mut size), 0);
            let mut buf = vec![0 as c_char; size];
            assert_eq!(
                fmi2SerializeFMUstate(c, state, buf.as_mut_ptr(), size - 1),
                Status::Error as c_int
            );
            assert_eq!(fmi2Reset(c), 0);
            assert_eq!(fmi2SerializeFMUstate(c, state, buf.as_mut_ptr(), size), 0);
            let mut back: *mut c_void = std::ptr::null_mut();
            assert_eq!(fmi2DeSerializeFMUstate(c, buf.as_ptr(), size, &mut back), 0);
            assert_eq!(*(back as *const FmuState), *(state as *const FmuState));
            assert_eq!(fmi2SetFMUstate(c, back), 0);
            assert_eq!(fmi2DoStep(c, 0.0, 0.02, 0), 0);
            assert_eq!(fmi2FreeFMUstate(c, &mut state), 0);
            assert_eq!(fmi2FreeFMUstate(c, &mut back), 0);
            assert!(state.is_null() && back.is_null());
            fmi2FreeInstance(c);
        }
    }
}
