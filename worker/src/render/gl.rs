//! Headless OpenGL contexts for MuJoCo: OSMesa (CPU, default) or EGL (Mesa surfaceless here,
//! NVIDIA on GPU nodes). Libraries are opened at run time, so a machine without one gets a clear
//! error naming the package instead of a link failure. One context per thread.

use std::ffi::{c_void, CString};
use std::sync::OnceLock;

use crate::error::{Result, WorkerError};

use farm_plan::render_config::Backend;

/// MuJoCo finds GL functions through whichever `*GetProcAddress` the process has loaded
/// globally, so a process commits to one backend: the first one opened.
static LOADED: OnceLock<(Backend, &'static libloading::os::unix::Library)> = OnceLock::new();

fn open_global(names: &[&str], package: &str) -> Result<&'static libloading::os::unix::Library> {
    use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
    let mut last = String::new();
    for name in names {
        // SAFETY: loading a system GL library runs its initialisers, which have no
        // preconditions on our side.
        match unsafe { Library::open(Some(name), RTLD_NOW | RTLD_GLOBAL) } {
            Ok(lib) => return Ok(Box::leak(Box::new(lib))),
            Err(e) => last = e.to_string(),
        }
    }
    Err(WorkerError::RenderBackend(format!(
        "cannot load {} ({last}); install it with `bash scripts/setup.sh` (Debian package {package})",
        names[0]
    )))
}

fn library(backend: Backend) -> Result<&'static libloading::os::unix::Library> {
    if let Some((b, lib)) = LOADED.get() {
        if *b != backend {
            return Err(WorkerError::RenderBackend(format!(
                "this process already renders with {}; one process uses one backend",
                b.as_str()
            )));
        }
        return Ok(lib);
    }
    let lib = match backend {
        Backend::Osmesa => open_global(&["libOSMesa.so.8", "libOSMesa.so"], "libosmesa6")?,
        Backend::Egl => open_global(&["libEGL.so.1", "libEGL.so"], "libegl1 + libegl-mesa0")?,
    };
    let (b, lib) = LOADED.get_or_init(|| (backend, lib));
    if *b != backend {
        return Err(WorkerError::RenderBackend(
            "render backends raced at start-up".into(),
        ));
    }
    Ok(lib)
}

fn sym<T: Copy>(lib: &libloading::os::unix::Library, name: &str) -> Result<T> {
    let c = CString::new(name).map_err(|_| WorkerError::RenderBackend(name.into()))?;
    // SAFETY: the caller names the symbol's C signature as `T`.
    unsafe { lib.get::<T>(c.as_bytes_with_nul()) }
        .map(|s| *s)
        .map_err(|e| WorkerError::RenderBackend(format!("{name}: {e}")))
}

/// A current OpenGL context on this thread.
pub struct GlContext {
    inner: Inner,
    /// Contexts are tied to the thread that made them current.
    _not_send: std::marker::PhantomData<*mut ()>,
}

enum Inner {
    Osmesa {
        ctx: *mut c_void,
        _buffer: Vec<u8>,
        destroy: unsafe extern "C" fn(*mut c_void),
    },
    Egl {
        display: *mut c_void,
        ctx: *mut c_void,
        destroy: unsafe extern "C" fn(*mut c_void, *mut c_void) -> u32,
        terminate: unsafe extern "C" fn(*mut c_void) -> u32,
    },
}

const OSMESA_RGBA: u32 = 0x1908;
const GL_UNSIGNED_BYTE: u32 = 0x1401;

const EGL_NONE: i32 = 0x3038;
const EGL_SURFACE_TYPE: i32 = 0x3033;
const EGL_PBUFFER_BIT: i32 = 0x0001;
const EGL_RENDERABLE_TYPE: i32 = 0x3040;
const EGL_OPENGL_BIT: i32 = 0x0008;
const EGL_RED_SIZE: i32 = 0x3024;
const EGL_GREEN_SIZE: i32 = 0x3023;
const EGL_BLUE_SIZE: i32 = 0x3022;
const EGL_ALPHA_SIZE: i32 = 0x3021;
const EGL_DEPTH_SIZE: i32 = 0x3025;
const EGL_OPENGL_API: u32 = 0x30A2;
const EGL_PLATFORM_SURFACELESS_MESA: u32 = 0x31DD;

impl GlContext {
    /// Creates a context and makes it current on this thread. `width` × `height` is only the
    /// size of the default framebuffer; MuJoCo renders into its own off-screen buffer.
    pub fn new(backend: Backend, width: u32, height: u32) -> Result<Self> {
        let lib = library(backend)?;
        let inner = match backend {
            Backend::Osmesa => Self::osmesa(lib, width, height)?,
            Backend::Egl => Self::egl(lib)?,
        };
        Ok(GlContext {
            inner,
            _not_send: std::marker::PhantomData,
        })
    }

    fn osmesa(lib: &libloading::os::unix::Library, width: u32, height: u32) -> Result<Inner> {
        type Create = unsafe extern "C" fn(u32, i32, i32, i32, *mut c_void) -> *mut c_void;
        type MakeCurrent = unsafe extern "C" fn(*mut c_void, *mut c_void, u32, i32, i32) -> u8;
        let create: Create = sym(lib, "OSMesaCreateContextExt")?;
        let make_current: MakeCurrent = sym(lib, "OSMesaMakeCurrent")?;
        let destroy: unsafe extern "C" fn(*mut c_void) = sym(lib, "OSMesaDestroyContext")?;
        // SAFETY: plain C calls with valid arguments; the buffer outlives the context (both
        // live in the returned value and the context is destroyed first in Drop).
        unsafe {
            let ctx = create(OSMESA_RGBA, 24, 8, 0, std::ptr::null_mut());
            if ctx.is_null() {
                return Err(WorkerError::RenderBackend(
                    "OSMesaCreateContextExt failed".into(),
                ));
            }
            let mut buffer = vec![0u8; (width.max(1) * height.max(1) * 4) as usize];
            if make_current(
                ctx,
                buffer.as_mut_ptr().cast(),
                GL_UNSIGNED_BYTE,
                width.max(1) as i32,
                height.max(1) as i32,
            ) == 0
            {
                destroy(ctx);
                return Err(WorkerError::RenderBackend(
                    "OSMesaMakeCurrent failed".into(),
                ));
            }
            Ok(Inner::Osmesa {
                ctx,
                _buffer: buffer,
                destroy,
            })
        }
    }

    fn egl(lib: &libloading::os::unix::Library) -> Result<Inner> {
        type GetProc = unsafe extern "C" fn(*const i8) -> *mut c_void;
        type GetPlatformDisplay = unsafe extern "C" fn(u32, *mut c_void, *const i32) -> *mut c_void;
        type GetDisplay = unsafe extern "C" fn(*mut c_void) -> *mut c_void;
        type Initialize = unsafe extern "C" fn(*mut c_void, *mut i32, *mut i32) -> u32;
        type ChooseConfig =
            unsafe extern "C" fn(*mut c_void, *const i32, *mut *mut c_void, i32, *mut i32) -> u32;
        type BindApi = unsafe extern "C" fn(u32) -> u32;
        type CreateContext =
            unsafe extern "C" fn(*mut c_void, *mut c_void, *mut c_void, *const i32) -> *mut c_void;
        type MakeCurrent =
            unsafe extern "C" fn(*mut c_void, *mut c_void, *mut c_void, *mut c_void) -> u32;
        let get_proc: GetProc = sym(lib, "eglGetProcAddress")?;
        let get_display: GetDisplay = sym(lib, "eglGetDisplay")?;
        let initialize: Initialize = sym(lib, "eglInitialize")?;
        let choose: ChooseConfig = sym(lib, "eglChooseConfig")?;
        let bind: BindApi = sym(lib, "eglBindAPI")?;
        let create: CreateContext = sym(lib, "eglCreateContext")?;
        let make_current: MakeCurrent = sym(lib, "eglMakeCurrent")?;
        let destroy = sym(lib, "eglDestroyContext")?;
        let terminate = sym(lib, "eglTerminate")?;
        // SAFETY: C calls per the EGL 1.5 spec; every pointer passed is valid or null as allowed.
        unsafe {
            let name = c"eglGetPlatformDisplayEXT";
            let platform = get_proc(name.as_ptr());
            let mut display = std::ptr::null_mut();
            if !platform.is_null() && std::env::var_os("FARM_EGL_DEFAULT_DISPLAY").is_none() {
                let f: GetPlatformDisplay = std::mem::transmute(platform);
                display = f(
                    EGL_PLATFORM_SURFACELESS_MESA,
                    std::ptr::null_mut(),
                    std::ptr::null(),
                );
            }
            if display.is_null() {
                display = get_display(std::ptr::null_mut());
            }
            if display.is_null() {
                return Err(WorkerError::RenderBackend("no EGL display".into()));
            }
            let (mut major, mut minor) = (0, 0);
            if initialize(display, &mut major, &mut minor) == 0 {
                return Err(WorkerError::RenderBackend("eglInitialize failed".into()));
            }
            let attribs = [
                EGL_SURFACE_TYPE,
                EGL_PBUFFER_BIT,
                EGL_RENDERABLE_TYPE,
                EGL_OPENGL_BIT,
                EGL_RED_SIZE,
                8,
                EGL_GREEN_SIZE,
                8,
                EGL_BLUE_SIZE,
                8,
                EGL_ALPHA_SIZE,
                8,
                EGL_DEPTH_SIZE,
                24,
                EGL_NONE,
            ];
            let mut config = std::ptr::null_mut();
            let mut n = 0;
            if choose(display, attribs.as_ptr(), &mut config, 1, &mut n) == 0 || n < 1 {
                return Err(WorkerError::RenderBackend(
                    "eglChooseConfig found no OpenGL config".into(),
                ));
            }
            if bind(EGL_OPENGL_API) == 0 {
                return Err(WorkerError::RenderBackend(
                    "eglBindAPI(OpenGL) failed".into(),
                ));
            }
            let ctx = create(display, config, std::ptr::null_mut(), [EGL_NONE].as_ptr());
            if ctx.is_null() {
                return Err(WorkerError::RenderBackend("eglCreateContext failed".into()));
            }
            if make_current(display, std::ptr::null_mut(), std::ptr::null_mut(), ctx) == 0 {
                return Err(WorkerError::RenderBackend(
                    "eglMakeCurrent (surfaceless) failed".into(),
                ));
            }
            Ok(Inner::Egl {
                display,
                ctx,
                destroy,
                terminate,
            })
        }
    }
}

impl Drop for GlContext {
    fn drop(&mut self) {
        // SAFETY: the handles were created by the matching library and are destroyed once.
        unsafe {
            match &self.inner {
                Inner::Osmesa { ctx, destroy, .. } => destroy(*ctx),
                Inner::Egl {
                    display,
                    ctx,
                    destroy,
                    terminate,
                } => {
                    destroy(*display, *ctx);
                    // The display is shared by every context of the process (EGL returns the
                    // same handle), so it is not terminated here: other threads may render.
                    let _ = terminate;
                }
            }
        }
    }
}
