//! The one owner of MuJoCo FFI over a compiled model and its data: MJCF → `mjModel` + `mjData`
//! (one parse / compile / make-data path), every raw read and write of their arrays behind a
//! bounds-checked method, and freeing. The renderer's `mjv_*` / `mjr_*` calls take the raw
//! pointers from here but never write model fields themselves.

use std::ffi::{CStr, CString};
use std::ptr::NonNull;

use mujoco_rs::mujoco_c as c;

/// The linked MuJoCo library's version string (for example `3.17.0`).
pub fn version() -> String {
    // SAFETY: mj_versionString returns a pointer to a static NUL-terminated string.
    unsafe { CStr::from_ptr(c::mj_versionString()) }
        .to_string_lossy()
        .into_owned()
}

/// Why an MJCF document did not become a model.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum LoadError {
    /// The document holds a NUL byte, which the C parser cannot take.
    Nul,
    /// The parser's own message.
    Parse(String),
    /// `mj_compile` failed (MuJoCo reports why only to its warning handler).
    Compile,
    /// `mj_makeData` failed.
    MakeData,
}

impl LoadError {
    /// The message callers have always reported; `what` names the model in the compile error
    /// ("scene", "referee model"), the only message the two callers worded differently.
    pub(crate) fn message(self, what: &str) -> String {
        match self {
            LoadError::Nul => "NUL byte in MJCF".into(),
            LoadError::Parse(msg) => msg,
            LoadError::Compile => format!("MuJoCo could not compile the {what}"),
            LoadError::MakeData => "mj_makeData failed".into(),
        }
    }
}

/// A compiled model and its simulation data, owned together and freed together.
///
/// Array accessors index with Rust bounds checks against the model's own counts, so an index
/// out of range panics instead of writing outside MuJoCo's buffers.
pub(crate) struct Model {
    model: NonNull<c::mjModel>,
    data: NonNull<c::mjData>,
}

// SAFETY: the model and data are owned exclusively by this value (the raw-pointer getters are
// crate-private and only used for calls made while `self` is borrowed), and MuJoCo keeps no
// thread-local state for a model or its physics, so moving both to another thread is sound.
// Types that add GL state (the renderer's scene) stay !Send through their own fields.
unsafe impl Send for Model {}

/// `rows × width` elements of a model or data array as a slice (empty when there are none:
/// MuJoCo leaves the pointer of an empty array null).
///
/// # Safety
/// `ptr` must point to at least `rows × width` initialised elements that live, unwritten by
/// anyone else, for `'a`.
unsafe fn array<'a, T>(ptr: *const T, rows: usize, width: usize) -> &'a [T] {
    if rows * width == 0 || ptr.is_null() {
        return &[];
    }
    // SAFETY: non-null, and valid for `rows × width` elements by the caller's contract.
    unsafe { std::slice::from_raw_parts(ptr, rows * width) }
}

/// The mutable counterpart of [`array`].
///
/// # Safety
/// As for [`array`], and no other reference to the elements may exist for `'a`.
unsafe fn array_mut<'a, T>(ptr: *mut T, rows: usize, width: usize) -> &'a mut [T] {
    if rows * width == 0 || ptr.is_null() {
        return &mut [];
    }
    // SAFETY: non-null, valid and exclusive for `rows × width` elements by the caller's contract.
    unsafe { std::slice::from_raw_parts_mut(ptr, rows * width) }
}

/// A MuJoCo size as an index bound (sizes are never negative; treat a negative one as empty).
fn count(n: i64) -> usize {
    usize::try_from(n).unwrap_or(0)
}

impl Model {
    /// Parses and compiles MJCF `xml` and makes its data (not yet forwarded).
    pub(crate) fn from_xml(xml: &str) -> Result<Self, LoadError> {
        let xml_c = CString::new(xml).map_err(|_| LoadError::Nul)?;
        let mut err = [0 as std::os::raw::c_char; 1024];
        // SAFETY: valid NUL-terminated XML and a writable error buffer of the stated length,
        // which MuJoCo NUL-terminates; every returned pointer is checked for null before use,
        // the spec is freed once after compiling, and the model on the make-data error path.
        unsafe {
            let spec = c::mj_parseXMLString(
                xml_c.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr(),
                err.len() as i32,
            );
            if spec.is_null() {
                let msg = CStr::from_ptr(err.as_ptr()).to_string_lossy().into_owned();
                return Err(LoadError::Parse(msg));
            }
            let model = c::mj_compile(spec, std::ptr::null());
            c::mj_deleteSpec(spec);
            let model = NonNull::new(model).ok_or(LoadError::Compile)?;
            let Some(data) = NonNull::new(c::mj_makeData(model.as_ptr())) else {
                c::mj_deleteModel(model.as_ptr());
                return Err(LoadError::MakeData);
            };
            Ok(Model { model, data })
        }
    }

    fn m(&self) -> &c::mjModel {
        // SAFETY: `model` is a live compiled model for the lifetime of `self`; MuJoCo writes the
        // struct itself only through `&mut self` methods.
        unsafe { self.model.as_ref() }
    }

    fn m_mut(&mut self) -> &mut c::mjModel {
        // SAFETY: as in `m`, and `&mut self` makes the borrow exclusive.
        unsafe { self.model.as_mut() }
    }

    fn d(&self) -> &c::mjData {
        // SAFETY: `data` is live for the lifetime of `self`; MuJoCo writes it only inside the
        // `&mut self` methods (step, forward, reset) or through `data_ptr(&mut self)`.
        unsafe { self.data.as_ref() }
    }

    /// Raw model pointer for the renderer's `mjv_*` / `mjr_*` calls, which only read it.
    pub(crate) fn model_ptr(&self) -> *const c::mjModel {
        self.model.as_ptr()
    }

    /// Raw data pointer for `mjv_updateScene`; `&mut self` because MuJoCo may write the data.
    pub(crate) fn data_ptr(&mut self) -> *mut c::mjData {
        self.data.as_ptr()
    }

    /// Number of generalised positions.
    pub(crate) fn nq(&self) -> usize {
        count(self.m().nq)
    }

    /// Number of degrees of freedom.
    pub(crate) fn nv(&self) -> usize {
        count(self.m().nv)
    }

    /// Number of geoms.
    pub(crate) fn ngeom(&self) -> usize {
        count(self.m().ngeom)
    }

    /// Number of bodies, the world body included.
    pub(crate) fn nbody(&self) -> usize {
        count(self.m().nbody)
    }

    /// Number of textures.
    pub(crate) fn ntex(&self) -> usize {
        count(self.m().ntex)
    }

    /// Number of lights.
    pub(crate) fn nlight(&self) -> usize {
        count(self.m().nlight)
    }

    /// Simulation time step (s).
    pub(crate) fn timestep(&self) -> f64 {
        self.m().opt.timestep
    }

    /// Generalised positions (`nq`).
    pub(crate) fn qpos(&self) -> &[f64] {
        // SAFETY: `qpos` holds `nq` numbers owned by `data`; the borrow of `self` keeps it alive
        // and prevents a concurrent step.
        unsafe { array(self.d().qpos, self.nq(), 1) }
    }

    /// Mutable generalised positions.
    pub(crate) fn qpos_mut(&mut self) -> &mut [f64] {
        let n = self.nq();
        // SAFETY: as in `qpos`, exclusive through `&mut self`.
        unsafe { array_mut(self.d().qpos, n, 1) }
    }

    /// Generalised velocities (`nv`).
    pub(crate) fn qvel(&self) -> &[f64] {
        // SAFETY: `qvel` holds `nv` numbers owned by `data`.
        unsafe { array(self.d().qvel, self.nv(), 1) }
    }

    /// Mutable generalised velocities.
    pub(crate) fn qvel_mut(&mut self) -> &mut [f64] {
        let n = self.nv();
        // SAFETY: as in `qvel`, exclusive through `&mut self`.
        unsafe { array_mut(self.d().qvel, n, 1) }
    }

    /// Sets the applied wrench of `body` (force then torque, world frame, at the centre of mass).
    pub(crate) fn set_xfrc_applied(&mut self, body: usize, wrench: [f64; 6]) {
        let n = self.nbody();
        // SAFETY: `xfrc_applied` holds 6 numbers per body; exclusive through `&mut self`.
        let f = unsafe { array_mut(self.d().xfrc_applied, n, 6) };
        f[6 * body..6 * body + 6].copy_from_slice(&wrench);
    }

    /// Position of `body` after the last step or forward.
    pub(crate) fn xpos(&self, body: usize) -> [f64; 3] {
        // SAFETY: `xpos` holds 3 numbers per body.
        let p = unsafe { array(self.d().xpos, self.nbody(), 3) };
        let mut out = [0.0; 3];
        out.copy_from_slice(&p[3 * body..3 * body + 3]);
        out
    }

    /// Row-major rotation matrix of `body` after the last step or forward.
    pub(crate) fn xmat(&self, body: usize) -> [f64; 9] {
        // SAFETY: `xmat` holds 9 numbers per body.
        let r = unsafe { array(self.d().xmat, self.nbody(), 9) };
        let mut out = [0.0; 9];
        out.copy_from_slice(&r[9 * body..9 * body + 9]);
        out
    }

    /// Mass of `body` (kg).
    pub(crate) fn body_mass(&self, body: usize) -> f64 {
        // SAFETY: `body_mass` holds one number per body.
        let m = unsafe { array(self.m().body_mass, self.nbody(), 1) };
        m[body]
    }

    /// Sets the mass of `body` (kg); MuJoCo reads it afresh every step.
    pub(crate) fn set_body_mass(&mut self, body: usize, mass: f64) {
        let n = self.nbody();
        // SAFETY: as in `body_mass`, exclusive through `&mut self`; written between steps.
        let m = unsafe { array_mut(self.m_mut().body_mass, n, 1) };
        m[body] = mass;
    }

    /// Diagonal inertia of `body` in its principal frame (kg m²).
    pub(crate) fn body_inertia(&self, body: usize) -> [f64; 3] {
        // SAFETY: `body_inertia` holds 3 numbers per body.
        let i = unsafe { array(self.m().body_inertia, self.nbody(), 3) };
        [i[3 * body], i[3 * body + 1], i[3 * body + 2]]
    }

    /// Sets the diagonal inertia of `body`.
    pub(crate) fn set_body_inertia(&mut self, body: usize, inertia: [f64; 3]) {
        let n = self.nbody();
        // SAFETY: as in `body_inertia`, exclusive through `&mut self`; written between steps.
        let dst = unsafe { array_mut(self.m_mut().body_inertia, n, 3) };
        dst[3 * body..3 * body + 3].copy_from_slice(&inertia);
    }

    /// Sets the sliding (first) friction coefficient of `geom`; torsional and rolling stay.
    pub(crate) fn set_geom_sliding_friction(&mut self, geom: usize, mu: f64) {
        let n = self.ngeom();
        // SAFETY: `geom_friction` holds 3 numbers per geom, exclusive through `&mut self`.
        let f = unsafe { array_mut(self.m_mut().geom_friction, n, 3) };
        f[3 * geom] = mu;
    }

    /// Sets the contact priority of `geom`: of two geoms in contact, the one with the higher
    /// priority gives the contact its friction (equal priorities take the larger friction).
    pub(crate) fn set_geom_priority(&mut self, geom: usize, priority: i32) {
        let n = self.ngeom();
        // SAFETY: `geom_priority` holds one int per geom, exclusive through `&mut self`.
        let p = unsafe { array_mut(self.m_mut().geom_priority, n, 1) };
        p[geom] = priority;
    }

    /// Sets the collision filter bits of `geom` (0 and 0 take it out of collisions).
    pub(crate) fn set_geom_contact_filter(&mut self, geom: usize, contype: i32, conaffinity: i32) {
        let n = self.ngeom();
        let m = self.m_mut();
        // SAFETY: one contype and one conaffinity per geom, exclusive through `&mut self`.
        unsafe {
            array_mut(m.geom_contype, n, 1)[geom] = contype;
            array_mut(m.geom_conaffinity, n, 1)[geom] = conaffinity;
        }
    }

    /// The two geoms of every contact after the last step or forward.
    pub(crate) fn contact_geoms(&self) -> impl Iterator<Item = [i32; 2]> + '_ {
        let n = usize::try_from(self.d().ncon).unwrap_or(0);
        // SAFETY: `contact` holds `ncon` valid entries after a step or forward, and `data` is
        // not written while `self` is borrowed.
        let contacts = unsafe { array(self.d().contact, n, 1) };
        contacts.iter().map(|ct| ct.geom)
    }

    /// The two geoms and the world-frame force of every contact after the last step or
    /// forward (`mj_contactForce` rotated out of the contact frame; its sign is MuJoCo's, which
    /// callers that want a magnitude discard).
    pub(crate) fn contact_forces(&self) -> Vec<([i32; 2], [f64; 3])> {
        let n = usize::try_from(self.d().ncon).unwrap_or(0);
        // SAFETY: as in `contact_geoms`.
        let contacts = unsafe { array(self.d().contact, n, 1) };
        let mut out = Vec::with_capacity(n);
        for (i, ct) in contacts.iter().enumerate() {
            let mut f = [0.0f64; 6];
            // SAFETY: `i < ncon`, both pointers are live, and `f` holds the 6 numbers written.
            unsafe { c::mj_contactForce(self.m(), self.d(), i as i32, &mut f) };
            // The frame's rows are the normal and the two tangents, in world coordinates.
            let r = &ct.frame;
            let world = [0, 1, 2].map(|a| f[0] * r[a] + f[1] * r[3 + a] + f[2] * r[6 + a]);
            out.push((ct.geom, world));
        }
        out
    }

    /// The two geoms and the sliding friction of every contact after the last step or forward.
    #[cfg(test)]
    pub(crate) fn contact_frictions(&self) -> Vec<([i32; 2], f64)> {
        let n = usize::try_from(self.d().ncon).unwrap_or(0);
        // SAFETY: as in `contact_geoms`.
        let contacts = unsafe { array(self.d().contact, n, 1) };
        contacts
            .iter()
            .map(|ct| (ct.geom, ct.friction[0]))
            .collect()
    }

    /// `mj_resetData`: time 0, the model's default state, no applied forces or warm start.
    pub(crate) fn reset(&mut self) {
        // SAFETY: live model and data, exclusive through `&mut self`.
        unsafe { c::mj_resetData(self.model.as_ptr(), self.data.as_ptr()) }
    }

    /// `mj_forward`: recomputes positions, contacts and everything derived from the state.
    pub(crate) fn forward(&mut self) {
        // SAFETY: live model and data, exclusive through `&mut self`.
        unsafe { c::mj_forward(self.model.as_ptr(), self.data.as_ptr()) }
    }

    /// `mj_step`: advances one time step.
    pub(crate) fn step(&mut self) {
        // SAFETY: live model and data, exclusive through `&mut self`.
        unsafe { c::mj_step(self.model.as_ptr(), self.data.as_ptr()) }
    }

    /// Distance along a ray to the first geom hit (m) and that geom, or `None`; every geom
    /// group and static geoms included, no body excluded.
    pub(crate) fn ray(&self, from: [f64; 3], dir: [f64; 3]) -> Option<(f64, i32)> {
        let mut geom = -1;
        // SAFETY: live model and data, only read; arrays of 3 doubles; a null geom-group mask
        // and normal are allowed by mj_ray.
        let d = unsafe {
            c::mj_ray(
                self.model.as_ptr(),
                self.data.as_ptr(),
                &from,
                &dir,
                std::ptr::null(),
                true,
                -1,
                &mut geom,
                std::ptr::null_mut(),
            )
        };
        (d >= 0.0).then_some((d, geom))
    }

    /// The model's extent (m), the unit of the clipping planes.
    pub(crate) fn extent(&self) -> f64 {
        self.m().stat.extent
    }

    /// Near and far clipping planes as fractions of the extent (`vis.map.znear`, `zfar`).
    pub(crate) fn clip_fractions(&self) -> (f32, f32) {
        let map = &self.m().vis.map;
        (map.znear, map.zfar)
    }

    /// Sets the off-screen multisampling (`vis.quality.offsamples`) that the next render context
    /// made from this model gets.
    pub(crate) fn set_offsamples(&mut self, samples: i32) {
        self.m_mut().vis.quality.offsamples = samples;
    }

    /// Sets the RGBA of `geom`.
    pub(crate) fn set_geom_rgba(&mut self, geom: usize, rgba: [f32; 4]) {
        let n = self.ngeom();
        // SAFETY: `geom_rgba` holds 4 numbers per geom, exclusive through `&mut self`.
        let dst = unsafe { array_mut(self.m_mut().geom_rgba, n, 4) };
        dst[4 * geom..4 * geom + 4].copy_from_slice(&rgba);
    }

    /// Overwrites the texels of RGB texture `tex` (rows of `width × 3` bytes). Writes nothing
    /// and returns false unless `tex` exists, has 3 channels and exactly `rgb.len()` bytes.
    pub(crate) fn set_texture_rgb(&mut self, tex: usize, rgb: &[u8]) -> bool {
        let (ntex, ndata) = (self.ntex(), count(self.m().ntexdata));
        if tex >= ntex {
            return false;
        }
        let m = self.m_mut();
        // SAFETY: `tex_nchannel`, `tex_width`, `tex_height` and `tex_adr` hold one entry per
        // texture and `tex_data` holds `ntexdata` bytes; exclusive through `&mut self`.
        let (nchannel, width, height, adr, data) = unsafe {
            (
                array(m.tex_nchannel, ntex, 1)[tex],
                array(m.tex_width, ntex, 1)[tex],
                array(m.tex_height, ntex, 1)[tex],
                array(m.tex_adr, ntex, 1)[tex],
                array_mut(m.tex_data, ndata, 1),
            )
        };
        let len = count(width.into()) * count(height.into()) * 3;
        let adr = count(adr);
        if nchannel != 3 || rgb.len() != len || adr + len > data.len() {
            return false;
        }
        data[adr..adr + len].copy_from_slice(rgb);
        true
    }

    /// Turns light `light` on or off.
    pub(crate) fn set_light_active(&mut self, light: usize, active: bool) {
        let n = self.nlight();
        // SAFETY: `light_active` holds one flag per light, exclusive through `&mut self`.
        let a = unsafe { array_mut(self.m_mut().light_active, n, 1) };
        a[light] = active;
    }

    /// Sets light `light`'s position, direction (unit) and diffuse colour.
    pub(crate) fn set_light(
        &mut self,
        light: usize,
        pos: [f64; 3],
        dir: [f64; 3],
        diffuse: [f32; 3],
    ) {
        let n = self.nlight();
        let m = self.m_mut();
        let r = 3 * light..3 * light + 3;
        // SAFETY: `light_pos`, `light_dir` and `light_diffuse` hold 3 numbers per light, three
        // distinct arrays, exclusive through `&mut self`.
        unsafe {
            array_mut(m.light_pos, n, 3)[r.clone()].copy_from_slice(&pos);
            array_mut(m.light_dir, n, 3)[r.clone()].copy_from_slice(&dir);
            array_mut(m.light_diffuse, n, 3)[r].copy_from_slice(&diffuse);
        }
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: both were created in `from_xml`, are non-null, and are freed exactly once here,
        // the data before the model it was made from.
        unsafe {
            c::mj_deleteData(self.data.as_ptr());
            c::mj_deleteModel(self.model.as_ptr());
        }
    }
}
