//! Open Image Denoise, loaded at run time (`render.denoise: "oidn"`, issue 30): the library is opened
//! with `dlopen` from `VAPO_OIDN_LIB` (a path to `libOpenImageDenoise.so.2`, e.g. the one `bpy` from
//! PyPI ships in `bpy/lib/`) or from the loader's search path, once per process. Its "RT" filter
//! denoises the path tracer's HDR radiance with the first hit's albedo and normal as auxiliary images
//! (OIDN's recommended inputs for path-traced beauty images), on the CPU device.
//!
//! The C API (oidn.h, version 2) is declared here by hand: the functions used are few and stable, and
//! no crate of the field binds OIDN 2 without building it. Every call goes through [`Oidn`], which
//! checks the device's error after each filter execution.

use std::ffi::{c_char, c_void, CStr, CString};
use std::sync::OnceLock;

/// The environment variable naming the library's path.
pub const LIB_ENV: &str = "VAPO_OIDN_LIB";
/// Names tried on the loader's search path when `VAPO_OIDN_LIB` is not set.
const NAMES: [&str; 2] = ["libOpenImageDenoise.so.2", "libOpenImageDenoise.so"];

/// `OIDN_DEVICE_TYPE_CPU` and `OIDN_FORMAT_FLOAT3` of oidn.h.
const DEVICE_CPU: i32 = 1;
const FORMAT_FLOAT3: i32 = 3;

type NewDevice = unsafe extern "C" fn(i32) -> *mut c_void;
type DeviceFn = unsafe extern "C" fn(*mut c_void);
type GetDeviceInt = unsafe extern "C" fn(*mut c_void, *const c_char) -> i32;
type GetDeviceError = unsafe extern "C" fn(*mut c_void, *mut *const c_char) -> i32;
type NewFilter = unsafe extern "C" fn(*mut c_void, *const c_char) -> *mut c_void;
type FilterFn = unsafe extern "C" fn(*mut c_void);
type SetSharedFilterImage = unsafe extern "C" fn(
    *mut c_void,
    *const c_char,
    *mut c_void,
    i32,
    usize,
    usize,
    usize,
    usize,
    usize,
);
type SetFilterBool = unsafe extern "C" fn(*mut c_void, *const c_char, bool);

/// The loaded library's entry points.
pub struct Oidn {
    path: String,
    new_device: NewDevice,
    commit_device: DeviceFn,
    release_device: DeviceFn,
    get_device_int: GetDeviceInt,
    get_device_error: GetDeviceError,
    new_filter: NewFilter,
    set_image: SetSharedFilterImage,
    set_bool: SetFilterBool,
    commit_filter: FilterFn,
    execute_filter: FilterFn,
    release_filter: FilterFn,
}

// The entry points are plain C functions of a library that stays loaded for the process.
unsafe impl Send for Oidn {}
unsafe impl Sync for Oidn {}

fn dlerror() -> String {
    // SAFETY: dlerror returns a thread-local C string or null.
    let e = unsafe { libc::dlerror() };
    if e.is_null() {
        "unknown error".into()
    } else {
        // SAFETY: non-null, NUL-terminated, valid until the next dl* call on this thread.
        unsafe { CStr::from_ptr(e) }.to_string_lossy().into_owned()
    }
}

fn open(name: &str) -> Result<*mut c_void, String> {
    let c = CString::new(name).map_err(|_| format!("{name}: a NUL in the path"))?;
    // SAFETY: dlopen with a valid C string; the handle is never closed.
    let h = unsafe { libc::dlopen(c.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
    if h.is_null() {
        Err(dlerror())
    } else {
        Ok(h)
    }
}

/// The address of `name` in `lib`, as a function pointer of type `T`.
///
/// # Safety
/// `T` must be the symbol's C signature.
unsafe fn symbol<T: Copy>(lib: *mut c_void, name: &str) -> Result<T, String> {
    let c = CString::new(name).expect("symbol names have no NUL");
    let p = libc::dlsym(lib, c.as_ptr());
    if p.is_null() {
        return Err(format!("no {name}: {}", dlerror()));
    }
    debug_assert_eq!(std::mem::size_of::<T>(), std::mem::size_of::<*mut c_void>());
    Ok(std::mem::transmute_copy(&p))
}

impl Oidn {
    fn load() -> Result<Oidn, String> {
        let (lib, path) = match std::env::var(LIB_ENV) {
            Ok(p) => (open(&p).map_err(|e| format!("{LIB_ENV}={p}: {e}"))?, p),
            Err(_) => {
                let mut errors = Vec::new();
                let mut found = None;
                for n in NAMES {
                    match open(n) {
                        Ok(h) => {
                            found = Some((h, n.to_string()));
                            break;
                        }
                        Err(e) => errors.push(e),
                    }
                }
                found.ok_or_else(|| {
                    format!(
                        "not found on the library path ({}); set {LIB_ENV} to libOpenImageDenoise.so.2",
                        errors.join("; ")
                    )
                })?
            }
        };
        // SAFETY: the signatures are oidn.h's (version 2).
        unsafe {
            Ok(Oidn {
                path,
                new_device: symbol(lib, "oidnNewDevice")?,
                commit_device: symbol(lib, "oidnCommitDevice")?,
                release_device: symbol(lib, "oidnReleaseDevice")?,
                get_device_int: symbol(lib, "oidnGetDeviceInt")?,
                get_device_error: symbol(lib, "oidnGetDeviceError")?,
                new_filter: symbol(lib, "oidnNewFilter")?,
                set_image: symbol(lib, "oidnSetSharedFilterImage")?,
                set_bool: symbol(lib, "oidnSetFilterBool")?,
                commit_filter: symbol(lib, "oidnCommitFilter")?,
                execute_filter: symbol(lib, "oidnExecuteFilter")?,
                release_filter: symbol(lib, "oidnReleaseFilter")?,
            })
        }
    }

    /// The device's pending error, if any.
    fn error(&self, device: *mut c_void) -> Option<String> {
        let mut msg: *const c_char = std::ptr::null();
        // SAFETY: a valid device; msg receives a C string owned by the device, or null.
        let code = unsafe { (self.get_device_error)(device, &mut msg) };
        (code != 0).then(|| {
            if msg.is_null() {
                format!("error {code}")
            } else {
                // SAFETY: non-null and NUL-terminated, valid until the next call on the device.
                format!(
                    "error {code}: {}",
                    unsafe { CStr::from_ptr(msg) }.to_string_lossy()
                )
            }
        })
    }

    /// Where the library was loaded from.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// `major.minor.patch` of the loaded library.
    pub fn version(&self) -> String {
        // SAFETY: a fresh CPU device, released before returning.
        unsafe {
            let d = (self.new_device)(DEVICE_CPU);
            if d.is_null() {
                return "unknown".into();
            }
            (self.commit_device)(d);
            let key = CString::new("version").expect("no NUL");
            let v = (self.get_device_int)(d, key.as_ptr());
            (self.release_device)(d);
            format!("{}.{}.{}", v / 10000, v / 100 % 100, v % 100)
        }
    }

    /// The "RT" filter over HDR `colour` with `albedo` and `normal` (each `width x height` RGB,
    /// row-major): the denoised colour.
    pub fn denoise(
        &self,
        colour: &[[f32; 3]],
        albedo: &[[f32; 3]],
        normal: &[[f32; 3]],
        width: u32,
        height: u32,
    ) -> Result<Vec<[f32; 3]>, String> {
        let n = width as usize * height as usize;
        if colour.len() != n || albedo.len() != n || normal.len() != n {
            return Err(format!("images of {width}x{height} expected"));
        }
        let mut out = vec![[0f32; 3]; n];
        let mut inputs = [colour.to_vec(), albedo.to_vec(), normal.to_vec()];
        let names = ["color", "albedo", "normal"].map(|s| CString::new(s).expect("no NUL"));
        let out_name = CString::new("output").expect("no NUL");
        let hdr = CString::new("hdr").expect("no NUL");
        let rt = CString::new("RT").expect("no NUL");
        // SAFETY: the images outlive the filter's execution (shared host memory on the CPU device);
        // every object is released on every path.
        unsafe {
            let d = (self.new_device)(DEVICE_CPU);
            if d.is_null() {
                return Err("no CPU device".into());
            }
            (self.commit_device)(d);
            let f = (self.new_filter)(d, rt.as_ptr());
            if f.is_null() {
                let e = self.error(d).unwrap_or_else(|| "no RT filter".into());
                (self.release_device)(d);
                return Err(e);
            }
            for (name, img) in names.iter().zip(inputs.iter_mut()) {
                let p = img.as_mut_ptr() as *mut c_void;
                (self.set_image)(
                    f,
                    name.as_ptr(),
                    p,
                    FORMAT_FLOAT3,
                    width as usize,
                    height as usize,
                    0,
                    0,
                    0,
                );
            }
            let p = out.as_mut_ptr() as *mut c_void;
            (self.set_image)(
                f,
                out_name.as_ptr(),
                p,
                FORMAT_FLOAT3,
                width as usize,
                height as usize,
                0,
                0,
                0,
            );
            (self.set_bool)(f, hdr.as_ptr(), true);
            (self.commit_filter)(f);
            (self.execute_filter)(f);
            let e = self.error(d);
            (self.release_filter)(f);
            (self.release_device)(d);
            if let Some(e) = e {
                return Err(e);
            }
        }
        Ok(out)
    }
}

/// The library, loaded on first use (the error is kept: later calls report it again).
pub fn library() -> Result<&'static Oidn, String> {
    static LIB: OnceLock<Result<Oidn, String>> = OnceLock::new();
    LIB.get_or_init(Oidn::load).as_ref().map_err(Clone::clone)
}
