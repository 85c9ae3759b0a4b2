//! MuJoCo physics for the referee: one compiled model and its data, behind safe methods. All of
//! the referee's unsafe FFI lives here; every block says why it is sound.

use std::ffi::{CStr, CString};

use mujoco_rs::mujoco_c as c;

/// A compiled MuJoCo model of free boxes on a table, and its simulation state.
///
/// Layout the methods rely on (built by `super::mjcf`): geom 0 is the table, block `k` is body
/// `k + 1` with one free joint (qpos `7k..7k+7`, qvel `6k..6k+6`) and one geom `k + 1`.
pub struct MjSim {
    model: *mut c::mjModel,
    data: *mut c::mjData,
    blocks: usize,
    /// Each block's compiled mass and diagonal inertia, restored by `scale_mass(k, 1.0)`.
    mass0: Vec<(f64, [f64; 3])>,
}

// SAFETY: the model and data are owned exclusively by this value and MuJoCo keeps no
// thread-local state for physics; moving them to another thread is sound (no GL involved).
unsafe impl Send for MjSim {}

/// The MuJoCo library's version string (`3.3.0`).
pub fn version() -> String {
    // SAFETY: mj_versionString returns a pointer to a static NUL-terminated string.
    unsafe { CStr::from_ptr(c::mj_versionString()) }
        .to_string_lossy()
        .into_owned()
}

impl MjSim {
    /// Compiles `xml`, which must hold `blocks` free bodies laid out as described on the type.
    pub fn new(xml: &str, blocks: usize) -> Result<Self, String> {
        let xml_c = CString::new(xml).map_err(|_| "NUL byte in MJCF".to_string())?;
        let mut err = [0 as std::os::raw::c_char; 1024];
        // SAFETY: valid NUL-terminated XML and a writable error buffer of the stated length;
        // every returned pointer is checked for null before use and freed on the error paths.
        unsafe {
            let spec = c::mj_parseXMLString(
                xml_c.as_ptr(),
                std::ptr::null(),
                err.as_mut_ptr(),
                err.len() as i32,
            );
            if spec.is_null() {
                return Err(CStr::from_ptr(err.as_ptr()).to_string_lossy().into_owned());
            }
            let model = c::mj_compile(spec, std::ptr::null());
            c::mj_deleteSpec(spec);
            if model.is_null() {
                return Err("MuJoCo could not compile the referee model".into());
            }
            let data = c::mj_makeData(model);
            if data.is_null() {
                c::mj_deleteModel(model);
                return Err("mj_makeData failed".into());
            }
            let mut sim = MjSim {
                model,
                data,
                blocks,
                mass0: Vec::new(),
            };
            if (*model).nq as usize != 7 * blocks
                || (*model).nv as usize != 6 * blocks
                || (*model).ngeom as usize != blocks + 1
                || (*model).nbody as usize != blocks + 1
            {
                return Err("referee model layout does not match its blocks".into());
            }
            sim.mass0 = (1..=blocks)
                .map(|b| {
                    let i = std::slice::from_raw_parts((*model).body_inertia.add(3 * b), 3);
                    (*(*model).body_mass.add(b), [i[0], i[1], i[2]])
                })
                .collect();
            c::mj_forward(model, data);
            Ok(sim)
        }
    }

    /// Number of blocks.
    pub fn blocks(&self) -> usize {
        self.blocks
    }

    /// Simulation time step (s).
    pub fn timestep(&self) -> f64 {
        // SAFETY: `model` is a live compiled model for the lifetime of `self`.
        unsafe { (*self.model).opt.timestep }
    }

    /// Generalised positions (7 per block: position, quaternion w x y z).
    pub fn qpos(&self) -> &[f64] {
        // SAFETY: `qpos` holds `nq` = 7 × blocks numbers (checked in `new`), owned by `data`,
        // which lives as long as `self`; the borrow of `self` prevents a concurrent step.
        unsafe { std::slice::from_raw_parts((*self.data).qpos, 7 * self.blocks) }
    }

    /// Mutable generalised positions.
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        // SAFETY: as in `qpos`, and `&mut self` makes the borrow exclusive.
        unsafe { std::slice::from_raw_parts_mut((*self.data).qpos, 7 * self.blocks) }
    }

    /// Generalised velocities (6 per block: linear in the world frame, angular in the body's).
    pub fn qvel(&self) -> &[f64] {
        // SAFETY: `qvel` holds `nv` = 6 × blocks numbers (checked in `new`).
        unsafe { std::slice::from_raw_parts((*self.data).qvel, 6 * self.blocks) }
    }

    /// Mutable generalised velocities.
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        // SAFETY: as in `qvel`, exclusive through `&mut self`.
        unsafe { std::slice::from_raw_parts_mut((*self.data).qvel, 6 * self.blocks) }
    }

    /// Sets the external force (world frame, at the centre of mass) on block `k`.
    pub fn set_force(&mut self, k: usize, force: [f64; 3]) {
        debug_assert!(k < self.blocks);
        // SAFETY: `xfrc_applied` holds 6 numbers per body, nbody = blocks + 1; body k + 1 is
        // in range because k < blocks.
        unsafe {
            let f = std::slice::from_raw_parts_mut((*self.data).xfrc_applied.add(6 * (k + 1)), 6);
            f[..3].copy_from_slice(&force);
            f[3..].fill(0.0);
        }
    }

    /// Block `k`'s position and row-major rotation matrix after the last step or forward.
    pub fn pose(&self, k: usize) -> ([f64; 3], [f64; 9]) {
        debug_assert!(k < self.blocks);
        // SAFETY: `xpos` holds 3 and `xmat` 9 numbers per body; body k + 1 is in range.
        unsafe {
            let p = std::slice::from_raw_parts((*self.data).xpos.add(3 * (k + 1)), 3);
            let r = std::slice::from_raw_parts((*self.data).xmat.add(9 * (k + 1)), 9);
            let mut pos = [0.0; 3];
            let mut rot = [0.0; 9];
            pos.copy_from_slice(p);
            rot.copy_from_slice(r);
            (pos, rot)
        }
    }

    /// Mass of block `k` (kg).
    pub fn mass(&self, k: usize) -> f64 {
        debug_assert!(k < self.blocks);
        // SAFETY: `body_mass` holds one number per body; body k + 1 is in range.
        unsafe { *(*self.model).body_mass.add(k + 1) }
    }

    /// Scales block `k`'s mass and inertia by `factor` from their compiled values (1 restores
    /// them). MuJoCo recomputes the composite inertia from these every step, so a large factor
    /// makes the block as good as infinite mass in the contact solve.
    pub fn scale_mass(&mut self, k: usize, factor: f64) {
        debug_assert!(k < self.blocks && factor > 0.0);
        let (m, i) = self.mass0[k];
        // SAFETY: `body_mass` holds one and `body_inertia` three numbers per body, nbody =
        // blocks + 1 (checked in `new`); body k + 1 is in range. Written between steps.
        unsafe {
            *(*self.model).body_mass.add(k + 1) = m * factor;
            let dst =
                std::slice::from_raw_parts_mut((*self.model).body_inertia.add(3 * (k + 1)), 3);
            for (d, s) in dst.iter_mut().zip(i) {
                *d = s * factor;
            }
        }
    }

    /// Sets the sliding friction of every geom, the table's included.
    pub fn set_friction(&mut self, mu: f64) {
        // SAFETY: `geom_friction` holds 3 numbers per geom, ngeom = blocks + 1 (checked in
        // `new`); writing model parameters between steps is how MuJoCo expects them changed.
        unsafe {
            for g in 0..=self.blocks {
                *(*self.model).geom_friction.add(3 * g) = mu;
            }
        }
    }

    /// Turns block `k`'s collisions off or on (deletion).
    pub fn set_collides(&mut self, k: usize, on: bool) {
        debug_assert!(k < self.blocks);
        // SAFETY: one contype / conaffinity per geom; geom k + 1 is in range.
        unsafe {
            *(*self.model).geom_contype.add(k + 1) = i32::from(on);
            *(*self.model).geom_conaffinity.add(k + 1) = i32::from(on);
        }
    }

    /// Whether block `k` is in contact with anything after the last step.
    pub fn touching(&self, k: usize) -> bool {
        let g = (k + 1) as i32;
        // SAFETY: `contact` holds `ncon` valid entries after a step or forward.
        unsafe {
            let n = (*self.data).ncon.max(0) as usize;
            std::slice::from_raw_parts((*self.data).contact, n)
                .iter()
                .any(|ct| ct.geom[0] == g || ct.geom[1] == g)
        }
    }

    /// Starts over from `qpos` / `qvel` (time 0, no warm start, no applied forces).
    pub fn reset(&mut self, qpos: &[f64], qvel: &[f64]) {
        debug_assert_eq!(qpos.len(), 7 * self.blocks);
        debug_assert_eq!(qvel.len(), 6 * self.blocks);
        // SAFETY: live model and data; resetData clears every array it owns.
        unsafe { c::mj_resetData(self.model, self.data) };
        self.qpos_mut().copy_from_slice(qpos);
        self.qvel_mut().copy_from_slice(qvel);
        // SAFETY: live model and data.
        unsafe { c::mj_forward(self.model, self.data) };
    }

    /// Advances one time step.
    pub fn step(&mut self) {
        // SAFETY: live model and data, not borrowed elsewhere (`&mut self`).
        unsafe { c::mj_step(self.model, self.data) };
    }
}

impl Drop for MjSim {
    fn drop(&mut self) {
        // SAFETY: both were created in `new`, are non-null, and are freed exactly once here.
        unsafe {
            c::mj_deleteData(self.data);
            c::mj_deleteModel(self.model);
        }
    }
}
