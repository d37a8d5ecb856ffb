//! A small safe wrapper over the few functions of liblsl, the Lab Streaming
//! Layer's reference library, that smg's outlets need: the LSL clock, a
//! stream description, an outlet, and pushing one float or string sample
//! with its timestamp. The library is loaded at run time (as pylsl does)
//! from `SMG_LIBLSL` when set, else by the usual library names; nothing is
//! loaded unless a session asks for `--lsl`.
//!
//! Not here: what smg streams (the `streams` module's sink) or any queueing.

use std::ffi::{c_char, c_double, c_float, c_int, c_void, CString};
use std::sync::Arc;

use libloading::Library;

/// Where to get liblsl, for the one-line error.
pub const HOW_TO_GET: &str = "install pylsl (`pip install pylsl`; its wheel ships liblsl, e.g. \
     <venv>/lib/python3.*/site-packages/pylsl/lib/liblsl.so) and point SMG_LIBLSL at it, or \
     install a liblsl release package from https://github.com/sccn/liblsl/releases";

/// Library names tried when `SMG_LIBLSL` is not set.
const NAMES: &[&str] = &[
    "liblsl.so",
    "liblsl.so.2",
    "liblsl64.so",
    "liblsl.dylib",
    "lsl.dll",
];

const CFT_FLOAT32: c_int = 1;
const CFT_STRING: c_int = 3;
/// `lsl_channel_format_t` irregular rate.
pub const IRREGULAR_RATE: f64 = 0.0;

type Ptr = *mut c_void;

struct Api {
    local_clock: unsafe extern "C" fn() -> c_double,
    library_version: unsafe extern "C" fn() -> c_int,
    create_streaminfo: unsafe extern "C" fn(
        *const c_char,
        *const c_char,
        c_int,
        c_double,
        c_int,
        *const c_char,
    ) -> Ptr,
    destroy_streaminfo: unsafe extern "C" fn(Ptr),
    get_desc: unsafe extern "C" fn(Ptr) -> Ptr,
    append_child: unsafe extern "C" fn(Ptr, *const c_char) -> Ptr,
    append_child_value: unsafe extern "C" fn(Ptr, *const c_char, *const c_char) -> Ptr,
    create_outlet: unsafe extern "C" fn(Ptr, c_int, c_int) -> Ptr,
    destroy_outlet: unsafe extern "C" fn(Ptr),
    have_consumers: unsafe extern "C" fn(Ptr) -> c_int,
    wait_for_consumers: unsafe extern "C" fn(Ptr, c_double) -> c_int,
    push_sample_ftp: unsafe extern "C" fn(Ptr, *const c_float, c_double, c_int) -> c_int,
    push_sample_strtp: unsafe extern "C" fn(Ptr, *const *const c_char, c_double, c_int) -> c_int,
    /// Keeps the functions above valid.
    _lib: Library,
}

/// liblsl, loaded. Cheap to clone.
#[derive(Clone)]
pub struct Lsl {
    api: Arc<Api>,
    /// Where it was loaded from.
    pub path: String,
}

/// Why liblsl could not be used.
#[derive(Debug, thiserror::Error)]
pub enum LslError {
    #[error("--lsl: liblsl not found ({tried}); {HOW_TO_GET}")]
    NotFound { tried: String },
    #[error("--lsl: {path} is not a usable liblsl: {why}; {HOW_TO_GET}")]
    Unusable { path: String, why: String },
    #[error("--lsl: liblsl could not create the outlet {name:?}")]
    Outlet { name: String },
}

fn cstr(s: &str) -> CString {
    CString::new(s.replace('\0', " ")).expect("no NUL left")
}

impl Lsl {
    /// Loads liblsl from `SMG_LIBLSL`, else the usual names.
    pub fn load() -> Result<Lsl, LslError> {
        match std::env::var_os("SMG_LIBLSL") {
            Some(p) => {
                let path = p.to_string_lossy().into_owned();
                // SAFETY: loading a library runs its initialisers; liblsl's
                // are its own static set-up.
                let lib = unsafe { Library::new(&p) }.map_err(|e| LslError::Unusable {
                    path: format!("SMG_LIBLSL={path}"),
                    why: e.to_string(),
                })?;
                Lsl::from_library(lib, path)
            }
            None => {
                for name in NAMES {
                    // SAFETY: as above.
                    if let Ok(lib) = unsafe { Library::new(name) } {
                        return Lsl::from_library(lib, (*name).to_string());
                    }
                }
                Err(LslError::NotFound {
                    tried: format!("SMG_LIBLSL is not set; tried {}", NAMES.join(", ")),
                })
            }
        }
    }

    fn from_library(lib: Library, path: String) -> Result<Lsl, LslError> {
        macro_rules! sym {
            ($name:literal) => {
                // SAFETY: the symbol's type is liblsl's C declaration
                // (lsl_c.h, liblsl 1.13 and later).
                *unsafe { lib.get($name) }.map_err(|e| LslError::Unusable {
                    path: path.clone(),
                    why: e.to_string(),
                })?
            };
        }
        let api = Api {
            local_clock: sym!(b"lsl_local_clock\0"),
            library_version: sym!(b"lsl_library_version\0"),
            create_streaminfo: sym!(b"lsl_create_streaminfo\0"),
            destroy_streaminfo: sym!(b"lsl_destroy_streaminfo\0"),
            get_desc: sym!(b"lsl_get_desc\0"),
            append_child: sym!(b"lsl_append_child\0"),
            append_child_value: sym!(b"lsl_append_child_value\0"),
            create_outlet: sym!(b"lsl_create_outlet\0"),
            destroy_outlet: sym!(b"lsl_destroy_outlet\0"),
            have_consumers: sym!(b"lsl_have_consumers\0"),
            wait_for_consumers: sym!(b"lsl_wait_for_consumers\0"),
            push_sample_ftp: sym!(b"lsl_push_sample_ftp\0"),
            push_sample_strtp: sym!(b"lsl_push_sample_strtp\0"),
            _lib: lib,
        };
        Ok(Lsl {
            api: Arc::new(api),
            path,
        })
    }

    /// The LSL clock, s (monotonic; what LSL timestamps are on).
    pub fn local_clock(&self) -> f64 {
        // SAFETY: no arguments, no state.
        unsafe { (self.api.local_clock)() }
    }

    /// liblsl's version, e.g. 116 for 1.16.
    pub fn version(&self) -> i32 {
        // SAFETY: no arguments, no state.
        unsafe { (self.api.library_version)() }
    }

    /// A stream description to build an outlet from.
    pub fn stream_info(&self, spec: &StreamSpec) -> Result<Outlet, LslError> {
        let (name, kind, source) = (cstr(&spec.name), cstr(&spec.kind), cstr(&spec.source_id));
        let format = match spec.format {
            Format::Float32 => CFT_FLOAT32,
            Format::String => CFT_STRING,
        };
        let channels = spec.channels.len().max(1) as c_int;
        // SAFETY: valid C strings that outlive the call; liblsl copies them.
        let info = unsafe {
            (self.api.create_streaminfo)(
                name.as_ptr(),
                kind.as_ptr(),
                channels,
                spec.rate_hz,
                format,
                source.as_ptr(),
            )
        };
        if info.is_null() {
            return Err(LslError::Outlet {
                name: spec.name.clone(),
            });
        }
        let api = &self.api;
        let child = |parent: Ptr, name: &str| {
            let n = cstr(name);
            // SAFETY: `parent` is an element of `info`'s description.
            unsafe { (api.append_child)(parent, n.as_ptr()) }
        };
        let value = |parent: Ptr, name: &str, v: &str| {
            let (n, v) = (cstr(name), cstr(v));
            // SAFETY: as above; liblsl copies the strings.
            unsafe { (api.append_child_value)(parent, n.as_ptr(), v.as_ptr()) };
        };
        // SAFETY: `info` is a live stream info.
        let desc = unsafe { (api.get_desc)(info) };
        if !spec.channels.is_empty() {
            let chans = child(desc, "channels");
            for c in &spec.channels {
                let ch = child(chans, "channel");
                value(ch, "label", &c.label);
                value(ch, "unit", &c.unit);
                value(ch, "type", &c.kind);
            }
        }
        for (k, v) in &spec.meta {
            value(desc, k, v);
        }
        // SAFETY: `info` is live; the outlet keeps its own copy.
        let outlet = unsafe { (api.create_outlet)(info, 0, 360) };
        // SAFETY: `info` is not used after this.
        unsafe { (api.destroy_streaminfo)(info) };
        if outlet.is_null() {
            return Err(LslError::Outlet {
                name: spec.name.clone(),
            });
        }
        Ok(Outlet {
            lsl: self.clone(),
            ptr: outlet,
            channels: spec.channels.len().max(1),
            format: spec.format,
        })
    }
}

/// Sample type of a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Float32,
    String,
}

/// One channel's description (`desc/channels/channel`).
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub label: String,
    pub unit: String,
    pub kind: String,
}

/// What a stream is.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamSpec {
    pub name: String,
    /// LSL content type (`Control`, `Markers`).
    pub kind: String,
    pub format: Format,
    /// Nominal rate, Hz ([`IRREGULAR_RATE`] for markers).
    pub rate_hz: f64,
    /// Empty for a one-channel stream without a description.
    pub channels: Vec<Channel>,
    /// Lets a recorder re-attach to the same stream after a restart.
    pub source_id: String,
    /// Further `desc` entries (participant, session, software).
    pub meta: Vec<(String, String)>,
}

/// A live outlet: peers on the network can resolve it while it lives.
pub struct Outlet {
    lsl: Lsl,
    ptr: Ptr,
    channels: usize,
    format: Format,
}

// SAFETY: liblsl's outlets may be used from any thread (one at a time here:
// `push_*` take `&mut self`).
unsafe impl Send for Outlet {}

impl Outlet {
    /// Someone (an inlet, a recorder) is subscribed.
    pub fn has_consumers(&self) -> bool {
        // SAFETY: a live outlet.
        unsafe { (self.lsl.api.have_consumers)(self.ptr) != 0 }
    }

    /// Waits up to `timeout_s` for a subscriber; true if one came.
    pub fn wait_for_consumers(&self, timeout_s: f64) -> bool {
        // SAFETY: a live outlet.
        unsafe { (self.lsl.api.wait_for_consumers)(self.ptr, timeout_s) != 0 }
    }

    /// Pushes one float sample stamped `timestamp` (LSL clock, s).
    pub fn push_f32(&mut self, sample: &[f32], timestamp: f64) -> bool {
        assert!(self.format == Format::Float32 && sample.len() == self.channels);
        // SAFETY: `sample` holds exactly the outlet's channel count.
        unsafe { (self.lsl.api.push_sample_ftp)(self.ptr, sample.as_ptr(), timestamp, 1) == 0 }
    }

    /// Pushes one string sample (a one-channel marker stream).
    pub fn push_str(&mut self, marker: &str, timestamp: f64) -> bool {
        assert!(self.format == Format::String && self.channels == 1);
        let s = cstr(marker);
        let ptrs = [s.as_ptr()];
        // SAFETY: one valid C string for the one channel; liblsl copies it.
        unsafe { (self.lsl.api.push_sample_strtp)(self.ptr, ptrs.as_ptr(), timestamp, 1) == 0 }
    }
}

impl Drop for Outlet {
    fn drop(&mut self) {
        // SAFETY: the outlet is not used after this.
        unsafe { (self.lsl.api.destroy_outlet)(self.ptr) };
    }
}
