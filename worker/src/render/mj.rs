//! A compiled MuJoCo model of one scene with its visualisation state and two render contexts
//! (multisampled for RGB, single-sampled for segmentation and depth). Model and data FFI is
//! `crate::mujoco`; the `mjv_*` / `mjr_*` visualisation and GL calls stay here.

use std::mem::MaybeUninit;

use mujoco_rs::mujoco_c as c;

use crate::error::{Result, WorkerError};
use crate::mujoco::Model;

/// MuJoCo state for one scene. Must be used on the thread whose GL context is current, which is
/// why it is not `Send` (the scene and context boxes hold raw pointers), unlike [`Model`].
pub struct MjScene {
    model: Model,
    scn: Box<c::mjvScene>,
    opt: Box<c::mjvOption>,
    pert: Box<c::mjvPerturb>,
    con_rgb: Box<c::mjrContext>,
    con_seg: Box<c::mjrContext>,
    width: i32,
    height: i32,
}

fn boxed<T>(init: unsafe extern "C" fn(*mut T)) -> Box<T> {
    let mut b: Box<MaybeUninit<T>> = Box::new(MaybeUninit::uninit());
    // SAFETY: MuJoCo's mj*_default* functions initialise every field of the struct.
    unsafe {
        init(b.as_mut_ptr());
        Box::from_raw(Box::into_raw(b).cast::<T>())
    }
}

impl MjScene {
    /// Compiles `xml` and creates render contexts for `width` × `height`.
    pub fn new(xml: &str, width: u32, height: u32, msaa: u32) -> Result<Self> {
        let mut model =
            Model::from_xml(xml).map_err(|e| WorkerError::RenderModel(e.message("scene")))?;
        model.forward();

        let mut scn = boxed(c::mjv_defaultScene);
        // SAFETY: a live compiled model and a default-initialised scene, which mjv_makeScene
        // allocates once (freed once in Drop).
        unsafe { c::mjv_makeScene(model.model_ptr(), &mut *scn, 2000) };
        let opt = boxed(c::mjv_defaultOption);
        let pert = boxed(c::mjv_defaultPerturb);

        // Segmentation must not be multisampled: resolving MSAA blends the id colours at
        // silhouettes into other (valid-looking) ids, and depth from a multisampled buffer is
        // wrong there (docs/benchmarks.md "Rendering"). The context copies offsamples when made.
        model.set_offsamples(0);
        let mut con_seg = boxed(c::mjr_defaultContext);
        // SAFETY: a live model and a default-initialised context on this thread's current GL
        // context; allocated once here, freed once in Drop.
        unsafe { c::mjr_makeContext(model.model_ptr(), &mut *con_seg, 0) };
        model.set_offsamples(msaa as i32);
        let mut con_rgb = boxed(c::mjr_defaultContext);
        // SAFETY: as for con_seg.
        unsafe { c::mjr_makeContext(model.model_ptr(), &mut *con_rgb, 0) };
        let (off_w, off_h) = (con_rgb.offWidth, con_rgb.offHeight);
        // Built first so that Drop frees everything on the error path too.
        let scene = MjScene {
            model,
            scn,
            opt,
            pert,
            con_rgb,
            con_seg,
            width: width as i32,
            height: height as i32,
        };
        if off_w < width as i32 || off_h < height as i32 {
            return Err(WorkerError::Config {
                field: "render.width/height".into(),
                message: format!("{width}x{height} exceeds the off-screen buffer {off_w}x{off_h}"),
            });
        }
        Ok(scene)
    }

    /// The compiled model, for randomisation's writes.
    pub(crate) fn model_mut(&mut self) -> &mut Model {
        &mut self.model
    }

    fn viewport(&self) -> c::mjrRect {
        c::mjrRect {
            left: 0,
            bottom: 0,
            width: self.width,
            height: self.height,
        }
    }

    fn update(&mut self, camera: usize) {
        // SAFETY: mjv_defaultCamera initialises every field of the plain-data struct it is given.
        let mut cam: c::mjvCamera = unsafe {
            let mut cam = MaybeUninit::uninit();
            c::mjv_defaultCamera(cam.as_mut_ptr());
            cam.assume_init()
        };
        cam.type_ = c::mjtCamera_::mjCAMERA_FIXED as i32;
        cam.fixedcamid = camera as i32;
        let (model, data) = (self.model.model_ptr(), self.model.data_ptr());
        // SAFETY: model, data, option, perturbation and scene are valid and owned by self.
        unsafe {
            c::mjv_updateScene(
                model,
                data,
                &*self.opt,
                &*self.pert,
                &mut cam,
                c::mjtCatBit_::mjCAT_ALL as i32,
                &mut *self.scn,
            );
        }
    }

    fn prepare_rgb(&mut self, camera: usize, shadows: bool) {
        self.update(camera);
        self.scn.flags[c::mjtRndFlag_::mjRND_SEGMENT as usize] = 0;
        self.scn.flags[c::mjtRndFlag_::mjRND_IDCOLOR as usize] = 0;
        self.scn.flags[c::mjtRndFlag_::mjRND_SHADOW as usize] = u8::from(shadows);
    }

    /// RGB pass from `camera`: `width × height × 3` bytes, top row first.
    pub fn render_rgb(&mut self, camera: usize, shadows: bool) -> Vec<u8> {
        self.prepare_rgb(camera, shadows);
        let mut rgb = vec![0u8; (self.width * self.height * 3) as usize];
        // SAFETY: the buffer holds width × height × 3 bytes, as mjr_readPixels writes.
        unsafe {
            c::mjr_setBuffer(
                c::mjtFramebuffer_::mjFB_OFFSCREEN as i32,
                &mut *self.con_rgb,
            );
            c::mjr_render(self.viewport(), &mut *self.scn, &*self.con_rgb);
            c::mjr_readPixels(
                rgb.as_mut_ptr(),
                std::ptr::null_mut(),
                self.viewport(),
                &*self.con_rgb,
            );
        }
        flip_rows(&mut rgb, self.width as usize * 3);
        rgb
    }

    /// Segmentation pass from `camera`: per pixel the geom id (−1 = background) and the raw
    /// depth-buffer value, top row first.
    pub fn render_ids(&mut self, camera: usize) -> (Vec<i32>, Vec<f32>) {
        self.update(camera);
        self.scn.flags[c::mjtRndFlag_::mjRND_SEGMENT as usize] = 1;
        self.scn.flags[c::mjtRndFlag_::mjRND_IDCOLOR as usize] = 1;
        let n = (self.width * self.height) as usize;
        let mut rgb = vec![0u8; n * 3];
        let mut depth = vec![0f32; n];
        // SAFETY: buffers sized as mjr_readPixels writes; scn.geoms has scn.ngeom entries.
        let ids = unsafe {
            c::mjr_setBuffer(
                c::mjtFramebuffer_::mjFB_OFFSCREEN as i32,
                &mut *self.con_seg,
            );
            c::mjr_render(self.viewport(), &mut *self.scn, &*self.con_seg);
            c::mjr_readPixels(
                rgb.as_mut_ptr(),
                depth.as_mut_ptr(),
                self.viewport(),
                &*self.con_seg,
            );
            let geoms = std::slice::from_raw_parts(self.scn.geoms, self.scn.ngeom.max(0) as usize);
            rgb.chunks_exact(3)
                .map(|p| {
                    let id = i32::from(p[0]) | (i32::from(p[1]) << 8) | (i32::from(p[2]) << 16);
                    match geoms.get((id - 1).max(0) as usize) {
                        Some(g) if id > 0 && g.objtype == c::mjtObj::mjOBJ_GEOM as i32 => g.objid,
                        _ => -1,
                    }
                })
                .collect::<Vec<i32>>()
        };
        let mut ids = ids;
        flip_rows(&mut ids, self.width as usize);
        flip_rows(&mut depth, self.width as usize);
        (ids, depth)
    }

    /// The CPU limit for the benchmark: `n` bare `mjr_render` + `mjr_readPixels` calls of the
    /// RGB pass from `camera` into one reused buffer, after a single scene update.
    pub fn bare_rgb_loop(&mut self, camera: usize, shadows: bool, n: usize) {
        self.prepare_rgb(camera, shadows);
        let mut rgb = vec![0u8; (self.width * self.height * 3) as usize];
        // SAFETY: as in render_rgb.
        unsafe {
            c::mjr_setBuffer(
                c::mjtFramebuffer_::mjFB_OFFSCREEN as i32,
                &mut *self.con_rgb,
            );
            for _ in 0..n {
                c::mjr_render(self.viewport(), &mut *self.scn, &*self.con_rgb);
                c::mjr_readPixels(
                    rgb.as_mut_ptr(),
                    std::ptr::null_mut(),
                    self.viewport(),
                    &*self.con_rgb,
                );
            }
        }
        std::hint::black_box(&rgb);
    }

    /// Near and far clipping distances (m) used by the depth buffer.
    pub fn clip_planes(&self) -> (f64, f64) {
        let extent = self.model.extent();
        let (znear, zfar) = self.model.clip_fractions();
        (f64::from(znear) * extent, f64::from(zfar) * extent)
    }

    /// Distance along a ray to the first geom hit (m), or `None`.
    pub fn ray(&self, from: [f64; 3], dir: [f64; 3]) -> Option<(f64, i32)> {
        self.model.ray(from, dir)
    }

    /// Uploads texture `texid` after its data changed.
    pub fn upload_texture(&self, texid: i32) {
        // SAFETY: texid is within the model and con_rgb was made from it on this thread's
        // current GL context.
        unsafe {
            c::mjr_uploadTexture(self.model.model_ptr(), &*self.con_rgb, texid);
        }
    }

    /// Recomputes derived positions after light or camera changes.
    pub fn forward(&mut self) {
        self.model.forward();
    }
}

fn flip_rows<T: Copy>(buf: &mut [T], row: usize) {
    let rows = buf.len() / row;
    for r in 0..rows / 2 {
        let (top, bottom) = buf.split_at_mut((rows - 1 - r) * row);
        top[r * row..(r + 1) * row].swap_with_slice(&mut bottom[..row]);
    }
}

impl Drop for MjScene {
    fn drop(&mut self) {
        // SAFETY: each object was created once by MuJoCo in `new` and is freed once here. The
        // model and data they were made from are freed after this, when `model` drops.
        unsafe {
            c::mjr_freeContext(&mut *self.con_rgb);
            c::mjr_freeContext(&mut *self.con_seg);
            c::mjv_freeScene(&mut *self.scn);
        }
    }
}
