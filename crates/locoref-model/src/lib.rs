//! The Go2 plant: our MJCF (`assets/go2/go2.xml`), robot constants, the paper↔MuJoCo leg-order
//! mapping, MuJoCo loading with an error handler, and the Model/Data split — one shared
//! read-only [`Go2Model`] and per-environment mutable [`Go2Sim`] / [`DynamicsEvaluator`].

// Per-leg and per-joint loops index several parallel arrays; ranges read best here.
#![allow(clippy::needless_range_loop)]

pub mod constants;
pub mod dynamics;
pub mod physics;
pub mod scene;
pub mod sim;
pub mod stages;
pub mod terrain;

pub use dynamics::DynamicsEvaluator;
pub use physics::PhysicsConfig;
pub use scene::{BodyPose, GeomInfo, GeomShape, PoseProbe};
pub use sim::{Go2Sim, LegContacts};
pub use terrain::Heightfield;

use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;
use nalgebra::Vector3;
use std::ffi::CString;
use std::path::Path;
use std::sync::{Arc, Once};

/// The Go2 MJCF shipped with locoref (primitive geoms, floor included).
pub const GO2_XML: &str = include_str!("../../../assets/go2/go2.xml");

/// Errors of model loading and lookup.
#[derive(Debug, Clone, PartialEq)]
pub enum ModelError {
    /// MuJoCo rejected the model (its message).
    Load(String),
    /// A named element the controller needs is missing from the model.
    Missing(String),
    /// The model's sizes are not the Go2's.
    Shape(String),
}

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ModelError::Load(m) => write!(f, "MuJoCo could not load the model: {m}"),
            ModelError::Missing(m) => write!(f, "the model lacks {m}"),
            ModelError::Shape(m) => write!(f, "the model is not a Go2: {m}"),
        }
    }
}

impl std::error::Error for ModelError {}

static HANDLER: Once = Once::new();

fn mujoco_log_handler(msg: &MjLogMessage) {
    let level = msg.level();
    let text = format!(
        "{}{}",
        msg.subject(),
        msg.body().map(|b| format!(": {b}")).unwrap_or_default()
    );
    match level {
        MjtLogLevel::mjLOG_ERROR => {
            eprintln!("locoref: fatal MuJoCo error: {text}");
            eprintln!("locoref: MuJoCo cannot continue after an error; exiting with status 1");
        }
        MjtLogLevel::mjLOG_WARNING => eprintln!("locoref: MuJoCo warning: {text}"),
        _ => {}
    }
}

/// Installs locoref's MuJoCo log handler (once per process): warnings are printed to stderr;
/// an error prints a clear message before MuJoCo ends the process with status 1, instead of
/// exiting silently. Called by every constructor in this crate.
pub fn install_mujoco_handlers() {
    HANDLER.call_once(|| {
        // SAFETY: guarded by `Once`; the first MuJoCo use in this process goes through here.
        unsafe { mujoco_rs::logging::set_log_handler(mujoco_log_handler) };
    });
}

/// MuJoCo ids and addresses the controller and environment need.
#[derive(Debug, Clone, PartialEq)]
pub struct Go2Ids {
    /// Base body id.
    pub base_body: usize,
    /// Calf body id per paper leg.
    pub calf_body: [usize; 4],
    /// Thigh body id per paper leg.
    pub thigh_body: [usize; 4],
    /// Foot-centre site id per paper leg.
    pub foot_site: [usize; 4],
    /// Foot geom id per paper leg.
    pub foot_geom: [usize; 4],
    /// Floor geom id.
    pub floor_geom: usize,
    /// MuJoCo dof index of each paper generalized velocity (0..6 base, then paper joints).
    pub dof_perm: [usize; 18],
    /// Where the IMU and encoder readings lie in `sensordata`; `None` for a model without the
    /// sensors of `assets/go2/go2.xml`.
    pub sensors: Option<SensorAddrs>,
}

/// `sensordata` addresses of the Go2's sensors (paper leg order for the encoders).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorAddrs {
    /// `imu_quat`: the IMU site's orientation in the world (w, x, y, z).
    pub imu_quat: usize,
    /// `imu_gyro`: angular velocity in the IMU (base) frame (rad/s).
    pub imu_gyro: usize,
    /// `imu_acc`: specific force in the IMU (base) frame (m/s², +g up at rest).
    pub imu_acc: usize,
    /// `<leg>_<joint>_pos` per paper joint (rad).
    pub joint_pos: [usize; 12],
    /// `<leg>_<joint>_vel` per paper joint (rad/s).
    pub joint_vel: [usize; 12],
}

/// The static Go2 model (shared, read-only; clone the `Arc` per environment).
#[derive(Debug, Clone)]
pub struct Go2Model {
    /// The compiled MuJoCo model.
    pub mj: Arc<MjModel>,
    /// Ids and addresses.
    pub ids: Go2Ids,
    /// Viscous damping per paper joint (N·m·s/rad), from the model.
    pub joint_damping: [f64; 12],
    /// Position limits [lower, upper] per paper joint (rad), from the model's joint ranges.
    pub joint_range: [[f64; 2]; 12],
}

impl Go2Model {
    /// Loads the Go2 model shipped with locoref.
    pub fn load_default() -> Result<Self, ModelError> {
        Self::load_xml_string(GO2_XML)
    }

    /// Loads a Go2 MJCF from text (same element names as `assets/go2/go2.xml`).
    pub fn load_xml_string(xml: &str) -> Result<Self, ModelError> {
        install_mujoco_handlers();
        let mj = MjModel::from_xml_string(xml).map_err(|e| ModelError::Load(format!("{e:?}")))?;
        Self::from_mj(mj)
    }

    /// Loads a Go2 MJCF from a file (same element names as `assets/go2/go2.xml`).
    pub fn load_file(path: &Path) -> Result<Self, ModelError> {
        install_mujoco_handlers();
        if !path.is_file() {
            return Err(ModelError::Load(format!(
                "no such file: {}",
                path.display()
            )));
        }
        let mj = MjModel::from_xml(path)
            .map_err(|e| ModelError::Load(format!("{}: {e:?}", path.display())))?;
        Self::from_mj(mj)
    }

    fn from_mj(mj: MjModel) -> Result<Self, ModelError> {
        let m = mj.ffi();
        if m.nq != 19 || m.nv != 18 || m.nu != 12 {
            return Err(ModelError::Shape(format!(
                "expected nq=19, nv=18, nu=12, got nq={}, nv={}, nu={}",
                m.nq, m.nv, m.nu
            )));
        }
        let id = |kind: ffi::mjtObj, name: &str| -> Result<usize, ModelError> {
            let c = CString::new(name).expect("names have no NUL");
            // SAFETY: valid model pointer and NUL-terminated name.
            let i = unsafe { ffi::mj_name2id(m, kind as i32, c.as_ptr()) };
            if i < 0 {
                Err(ModelError::Missing(format!("{kind:?} named '{name}'")))
            } else {
                Ok(i as usize)
            }
        };
        let base_body = id(ffi::mjtObj::mjOBJ_BODY, "base")?;
        let mut calf_body = [0; 4];
        let mut thigh_body = [0; 4];
        let mut joint_range = [[0.0; 2]; 12];
        let mut foot_site = [0; 4];
        let mut foot_geom = [0; 4];
        let mut dof_perm = [0usize; 18];
        for i in 0..6 {
            dof_perm[i] = i;
        }
        let mut joint_damping = [0.0; 12];
        for (leg, &mj_leg) in constants::PAPER_TO_MJ.iter().enumerate() {
            let name = constants::MJ_LEGS[mj_leg];
            calf_body[leg] = id(ffi::mjtObj::mjOBJ_BODY, &format!("{name}_calf"))?;
            thigh_body[leg] = id(ffi::mjtObj::mjOBJ_BODY, &format!("{name}_thigh"))?;
            foot_site[leg] = id(ffi::mjtObj::mjOBJ_SITE, &format!("{name}_foot"))?;
            foot_geom[leg] = id(ffi::mjtObj::mjOBJ_GEOM, &format!("{name}_foot"))?;
            for (k, kind) in constants::JOINT_KINDS.iter().enumerate() {
                let jid = id(ffi::mjtObj::mjOBJ_JOINT, &format!("{name}_{kind}_joint"))?;
                // SAFETY: jid < njnt; arrays sized by the model.
                let dof = unsafe { *m.jnt_dofadr.add(jid) } as usize;
                let qadr = unsafe { *m.jnt_qposadr.add(jid) } as usize;
                if dof != 6 + 3 * mj_leg + k || qadr != 7 + 3 * mj_leg + k {
                    return Err(ModelError::Shape(format!(
                        "joint {name}_{kind}_joint at dof {dof}/qpos {qadr}, expected Menagerie order"
                    )));
                }
                dof_perm[6 + 3 * leg + k] = dof;
                joint_damping[3 * leg + k] = unsafe { *m.dof_damping.add(dof) };
                // SAFETY: jnt_range has 2·njnt entries.
                joint_range[3 * leg + k] =
                    unsafe { [*m.jnt_range.add(2 * jid), *m.jnt_range.add(2 * jid + 1)] };
            }
        }
        let floor_geom = id(ffi::mjtObj::mjOBJ_GEOM, "floor")?;
        let sensors = sensor_addrs(&mj)?;
        // Sensors are computed only by simulations that read them (`Go2Sim::enable_sensors`):
        // every other simulation steps exactly as the model without sensors does.
        let mut mj = mj;
        // SAFETY: the model is exclusively owned here.
        unsafe { mj.ffi_mut().opt.disableflags |= ffi::mjtDisableBit::mjDSBL_SENSOR as i32 };
        let ids = Go2Ids {
            base_body,
            calf_body,
            thigh_body,
            foot_site,
            foot_geom,
            floor_geom,
            dof_perm,
            sensors,
        };
        Ok(Self {
            mj: Arc::new(mj),
            ids,
            joint_damping,
            joint_range,
        })
    }

    /// Whether the model carries the Go2's IMU and encoder sensors.
    pub fn has_sensors(&self) -> bool {
        self.ids.sensors.is_some()
    }

    /// The contact and solver options compiled into the model (`[physics]` as the MJCF sets it).
    pub fn physics(&self) -> PhysicsConfig {
        // SAFETY: the foot geom ids were looked up in this model.
        unsafe { PhysicsConfig::read(self.mj.ffi(), &self.ids.foot_geom) }
    }

    /// Simulation timestep (s).
    pub fn timestep(&self) -> f64 {
        self.mj.ffi().opt.timestep
    }

    /// The trunk's mass (kg), centre of mass and principal inertias in the trunk frame
    /// (m, kg·m²) and the principal frame's orientation (w, x, y, z), as compiled.
    pub fn nominal_trunk(&self) -> (f64, Vector3<f64>, Vector3<f64>, [f64; 4]) {
        let m = self.mj.ffi();
        let b = self.ids.base_body;
        // SAFETY: body arrays sized by nbody (3 entries per body for ipos/inertia, 4 for iquat).
        unsafe {
            let v3 = |p: *const f64| Vector3::new(*p, *p.add(1), *p.add(2));
            let q = m.body_iquat.add(4 * b);
            (
                *m.body_mass.add(b),
                v3(m.body_ipos.add(3 * b)),
                v3(m.body_inertia.add(3 * b)),
                [*q, *q.add(1), *q.add(2), *q.add(3)],
            )
        }
    }

    /// Total mass (kg).
    pub fn total_mass(&self) -> f64 {
        let m = self.mj.ffi();
        (0..m.nbody as usize)
            .map(|b| unsafe { *m.body_mass.add(b) })
            .sum()
    }
}

/// The `sensordata` addresses of the sensors named as in `assets/go2/go2.xml`: all of them, none
/// (`None`), or an error naming the first one missing or of the wrong size.
fn sensor_addrs(mj: &MjModel) -> Result<Option<SensorAddrs>, ModelError> {
    let m = mj.ffi();
    let find = |name: &str, dim: i32| -> Result<Option<usize>, ModelError> {
        let c = CString::new(name).expect("names have no NUL");
        // SAFETY: valid model pointer and NUL-terminated name.
        let i = unsafe { ffi::mj_name2id(m, ffi::mjtObj::mjOBJ_SENSOR as i32, c.as_ptr()) };
        if i < 0 {
            return Ok(None);
        }
        // SAFETY: i < nsensor; arrays sized by the model.
        let (adr, got) = unsafe { (*m.sensor_adr.add(i as usize), *m.sensor_dim.add(i as usize)) };
        if got != dim {
            return Err(ModelError::Shape(format!(
                "sensor '{name}' has {got} values, expected {dim}"
            )));
        }
        Ok(Some(adr as usize))
    };
    let Some(imu_quat) = find("imu_quat", 4)? else {
        return Ok(None);
    };
    let need = |name: &str, dim: i32| {
        find(name, dim)?.ok_or_else(|| ModelError::Missing(format!("sensor '{name}'")))
    };
    let mut joint_pos = [0; 12];
    let mut joint_vel = [0; 12];
    for (leg, &mj_leg) in constants::PAPER_TO_MJ.iter().enumerate() {
        for (k, kind) in constants::JOINT_KINDS.iter().enumerate() {
            let name = format!("{}_{kind}", constants::MJ_LEGS[mj_leg]);
            joint_pos[3 * leg + k] = need(&format!("{name}_pos"), 1)?;
            joint_vel[3 * leg + k] = need(&format!("{name}_vel"), 1)?;
        }
    }
    Ok(Some(SensorAddrs {
        imu_quat,
        imu_gyro: need("imu_gyro", 3)?,
        imu_acc: need("imu_acc", 3)?,
        joint_pos,
        joint_vel,
    }))
}
