//! What a viewer needs from the model: the MJCF's geoms (shape, size, pose in their body,
//! colour) and the bodies' world poses at a simulation state, computed by MuJoCo's own forward
//! kinematics on a private `MjData` (never the simulator's).

use crate::{Go2Model, Go2Sim};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;
use std::ffi::CStr;
use std::sync::Arc;

/// Shape of a geom (MuJoCo's primitive types; our Go2 uses no meshes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum GeomShape {
    /// Infinite plane (the floor); size = [half x, half y, grid spacing], 0 meaning infinite.
    Plane,
    /// Sphere; size[0] = radius.
    Sphere,
    /// Capsule along the local z axis; size = [radius, half length].
    Capsule,
    /// Ellipsoid; size = semi-axes.
    Ellipsoid,
    /// Cylinder along the local z axis; size = [radius, half height].
    Cylinder,
    /// Box; size = half extents.
    Box,
    /// A type a viewer cannot draw from primitives (height field, mesh, SDF).
    Other,
}

/// One geom of the model, as the MJCF defines it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct GeomInfo {
    /// Geom name ("" if unnamed).
    pub name: String,
    /// Id of the body the geom is attached to (0: the world).
    pub body: usize,
    /// Shape.
    pub shape: GeomShape,
    /// MuJoCo size parameters (m; meaning per [`GeomShape`]).
    pub size: [f64; 3],
    /// Position in the body frame (m).
    pub pos_b: [f64; 3],
    /// Orientation in the body frame, quaternion (w, x, y, z).
    pub quat_b: [f64; 4],
    /// Colour: the material's when the geom has one, else the geom's own (RGBA, 0..1).
    pub rgba: [f32; 4],
}

/// Name of element `id` of kind `obj` ("" if unnamed).
fn name_of(m: &ffi::mjModel, obj: ffi::mjtObj, id: usize) -> String {
    // SAFETY: valid model and id; MuJoCo returns NULL or a NUL-terminated string in `names`.
    unsafe {
        let p = ffi::mj_id2name(m, obj as i32, id as i32);
        if p.is_null() {
            String::new()
        } else {
            CStr::from_ptr(p).to_string_lossy().into_owned()
        }
    }
}

impl Go2Model {
    /// Number of bodies, the world (body 0) included.
    pub fn nbody(&self) -> usize {
        self.mj.ffi().nbody as usize
    }

    /// Body names by id (index 0 is the world).
    pub fn body_names(&self) -> Vec<String> {
        let m = self.mj.ffi();
        (0..self.nbody())
            .map(|b| name_of(m, ffi::mjtObj::mjOBJ_BODY, b))
            .collect()
    }

    /// Every geom of the model in id order, floor included.
    pub fn geoms(&self) -> Vec<GeomInfo> {
        let m = self.mj.ffi();
        (0..m.ngeom as usize)
            .map(|g| {
                // SAFETY: per-geom arrays sized by ngeom (size/pos: 3, quat/rgba: 4); mat_rgba
                // sized 4·nmat and matid < nmat when non-negative.
                unsafe {
                    let shape = match *m.geom_type.add(g) {
                        0 => GeomShape::Plane,
                        2 => GeomShape::Sphere,
                        3 => GeomShape::Capsule,
                        4 => GeomShape::Ellipsoid,
                        5 => GeomShape::Cylinder,
                        6 => GeomShape::Box,
                        _ => GeomShape::Other,
                    };
                    let arr3 = |p: *const f64| [*p, *p.add(1), *p.add(2)];
                    let mat = *m.geom_matid.add(g);
                    let rgba_p = if mat >= 0 {
                        m.mat_rgba.add(4 * mat as usize)
                    } else {
                        m.geom_rgba.add(4 * g)
                    };
                    let q = m.geom_quat.add(4 * g);
                    GeomInfo {
                        name: name_of(m, ffi::mjtObj::mjOBJ_GEOM, g),
                        body: *m.geom_bodyid.add(g) as usize,
                        shape,
                        size: arr3(m.geom_size.add(3 * g)),
                        pos_b: arr3(m.geom_pos.add(3 * g)),
                        quat_b: [*q, *q.add(1), *q.add(2), *q.add(3)],
                        rgba: [*rgba_p, *rgba_p.add(1), *rgba_p.add(2), *rgba_p.add(3)],
                    }
                }
            })
            .collect()
    }
}

/// World pose of one body frame: position (m) and orientation quaternion (w, x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BodyPose {
    /// Position of the body frame's origin, world frame (m).
    pub pos_w: [f64; 3],
    /// Orientation of the body frame in the world, quaternion (w, x, y, z).
    pub quat_wb: [f64; 4],
}

/// Computes the bodies' world poses at a simulation's current generalized positions with
/// MuJoCo's forward kinematics on a private `MjData`, so the simulation itself is untouched.
///
/// After `mj_step` the simulator's own `xpos`/`xquat` still describe the state *before* the
/// integration; a probe gives the poses of the state the simulator is in now.
#[derive(Debug)]
pub struct PoseProbe {
    data: MjData<Arc<MjModel>>,
}

impl PoseProbe {
    /// A probe over `model`.
    pub fn new(model: &Go2Model) -> Self {
        Self {
            data: MjData::new(model.mj.clone()),
        }
    }

    /// Runs forward kinematics at `sim`'s generalized positions and writes the pose of every
    /// body (index = body id, 0 the world) into `out`.
    pub fn body_poses(&mut self, sim: &Go2Sim, out: &mut Vec<BodyPose>) {
        let src = sim.mj_data();
        let m = self.data.model().ffi() as *const ffi::mjModel;
        // SAFETY: both datas belong to models of the same sizes (the simulator's copy differs
        // from the shared model only in contact/friction parameters); nq entries copied.
        unsafe {
            let nq = (*m).nq as usize;
            let nbody = (*m).nbody as usize;
            let d = self.data.ffi_mut();
            std::ptr::copy_nonoverlapping(src.qpos, d.qpos, nq);
            ffi::mj_kinematics(m, d);
            out.clear();
            for b in 0..nbody {
                let p = d.xpos.add(3 * b);
                let q = d.xquat.add(4 * b);
                out.push(BodyPose {
                    pos_w: [*p, *p.add(1), *p.add(2)],
                    quat_wb: [*q, *q.add(1), *q.add(2), *q.add(3)],
                });
            }
        }
    }

    /// World position of geom `g` from the last [`body_poses`](Self::body_poses) call
    /// (MuJoCo's `geom_xpos`, m).
    pub fn geom_pos_w(&self, g: usize) -> [f64; 3] {
        let d = self.data.ffi();
        assert!(
            g < self.data.model().ffi().ngeom as usize,
            "geom {g} is not in the model"
        );
        // SAFETY: geom_xpos has 3·ngeom entries and g < ngeom.
        unsafe {
            let p = d.geom_xpos.add(3 * g);
            [*p, *p.add(1), *p.add(2)]
        }
    }
}
