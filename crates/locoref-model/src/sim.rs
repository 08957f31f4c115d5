//! The simulated plant of one environment: per-env MjData over the shared Go2 model.

use crate::constants::TORQUE_LIMITS;
use crate::{Go2Model, PhysicsConfig};
use locoref_control::types::{RobotState, SensorReadings, NJ};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::sync::Arc;

/// Contact forces on the legs' bodies, per paper leg (N): what contact-based reward terms
/// (air time, knee and shin collisions) read.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LegContacts {
    /// World-z magnitude of the total contact force on the foot geom.
    pub foot_force_z: [f64; 4],
    /// Magnitude of the total contact force on the thigh body.
    pub thigh_force: [f64; 4],
    /// Magnitude of the total contact force on the calf body's geoms other than the foot.
    pub calf_force: [f64; 4],
}

/// The MuJoCo data of one simulation, over the shared compiled model or over its own copy.
#[derive(Debug, Clone)]
enum SimData {
    /// Reads the shared [`Go2Model`]'s compiled model (one copy in memory for all envs).
    Shared(MjData<Arc<MjModel>>),
    /// Owns a modified model copy (randomized friction, non-default physics).
    Own(MjData<Box<MjModel>>),
}

/// One simulated Go2 (MuJoCo data) with paper-order state access and torque input.
///
/// A simulation steps over the shared compiled model until a per-environment physical
/// parameter (ground friction, `[physics]` options) differs from it; it then switches to its own
/// model copy (copy on write), so randomization never touches the shared [`Go2Model`] while
/// unmodified environments share one model in memory and cache.
/// Cloning copies the complete MuJoCo state (`mj_copyData`, warm start included), so a clone
/// continues bit-identically.
#[derive(Debug, Clone)]
pub struct Go2Sim {
    model: Go2Model,
    data: SimData,
    nominal_friction: Vec<f64>,
    /// Wall time spent inside `mj_step` since construction (ns) and the number of steps.
    physics_ns: u64,
    physics_steps: u64,
}

impl Go2Sim {
    /// Creates a simulation at the model's default pose.
    pub fn new(model: &Go2Model) -> Self {
        let data = SimData::Shared(MjData::new(model.mj.clone()));
        let m = model.mj.ffi();
        let nominal_friction = (0..m.ngeom as usize)
            .map(|g| unsafe { *m.geom_friction.add(3 * g) })
            .collect();
        Self {
            model: model.clone(),
            data,
            nominal_friction,
            physics_ns: 0,
            physics_steps: 0,
        }
    }

    /// Creates a simulation whose model copy uses the contact and solver options `physics`.
    pub fn with_physics(model: &Go2Model, physics: &PhysicsConfig) -> Self {
        let mut sim = Self::new(model);
        sim.set_physics(physics);
        sim
    }

    /// Sets this simulation's contact and solver options (its own model copy; the shared
    /// [`Go2Model`] is untouched).
    pub fn set_physics(&mut self, physics: &PhysicsConfig) {
        if self.physics() == *physics {
            return;
        }
        let feet = self.model.ids.foot_geom;
        // SAFETY: the model copy is owned by this simulation and contains the foot geoms.
        unsafe { physics.apply(self.model_mut(), &feet) }
    }

    /// The contact and solver options in effect.
    pub fn physics(&self) -> PhysicsConfig {
        // SAFETY: as for `set_physics`.
        unsafe { PhysicsConfig::read(self.mj_model(), &self.model.ids.foot_geom) }
    }

    /// Whether this simulation steps over the shared compiled model (no private copy).
    pub fn shares_model(&self) -> bool {
        matches!(self.data, SimData::Shared(_))
    }

    /// The compiled model this simulation steps with.
    pub fn mj_model(&self) -> &ffi::mjModel {
        match &self.data {
            SimData::Shared(d) => d.model().ffi(),
            SimData::Own(d) => d.model().ffi(),
        }
    }

    /// The raw MuJoCo data (for tests and tools).
    pub fn mj_data(&self) -> &ffi::mjData {
        match &self.data {
            SimData::Shared(d) => d.ffi(),
            SimData::Own(d) => d.ffi(),
        }
    }

    /// The raw MuJoCo data, mutable (for tests and tools).
    pub fn mj_data_mut(&mut self) -> &mut ffi::mjData {
        // SAFETY: the data is exclusively borrowed through `self`.
        match &mut self.data {
            SimData::Shared(d) => unsafe { d.ffi_mut() },
            SimData::Own(d) => unsafe { d.ffi_mut() },
        }
    }

    /// This simulation's own model copy, made on first use (copy on write of the shared one,
    /// with the current state carried over by `mj_copyData`).
    pub(crate) fn model_mut(&mut self) -> &mut ffi::mjModel {
        if let SimData::Shared(shared) = &self.data {
            let mut own = MjData::new(Box::new((*self.model.mj).clone()));
            shared
                .copy_to(&mut own)
                .expect("a copy of the same model has the same sizes");
            self.data = SimData::Own(own);
        }
        match &mut self.data {
            // SAFETY: the Box'd model copy is owned by this simulation alone.
            SimData::Own(d) => unsafe { d.model_mut().ffi_mut() },
            SimData::Shared(_) => unreachable!("converted above"),
        }
    }

    /// Wall time spent inside `mj_step` since construction (s) and the number of steps: the
    /// in-situ physics cost, for benchmarks that separate physics from everything else.
    pub fn physics_time(&self) -> (f64, u64) {
        (self.physics_ns as f64 * 1e-9, self.physics_steps)
    }

    /// Sets the sliding friction of the floor and the feet (foot-floor contacts use the feet's,
    /// which have priority) to `mu`; `None` restores the model's values.
    pub fn set_ground_friction(&mut self, mu: Option<f64>) {
        let ids = self.model.ids.clone();
        let geoms = || std::iter::once(ids.floor_geom).chain(ids.foot_geom);
        let target = |g: usize| mu.unwrap_or(self.nominal_friction[g]);
        let m = self.mj_model();
        // SAFETY: geom_friction has 3·ngeom entries.
        if geoms().all(|g| unsafe { *m.geom_friction.add(3 * g) } == target(g)) {
            return;
        }
        // Fixed-size (floor + four feet): no allocation on an episode reset.
        let mut targets = [(0usize, 0.0f64); 5];
        for (t, g) in targets.iter_mut().zip(geoms()) {
            *t = (g, target(g));
        }
        let m = self.model_mut();
        // SAFETY: the model copy is owned by this simulation; geom_friction has 3·ngeom entries.
        unsafe {
            for (g, f) in targets {
                *m.geom_friction.add(3 * g) = f;
            }
        }
    }

    /// Puts a point mass `added_mass` (kg; negative removes mass) at `offset_b` from the
    /// trunk's nominal centre of mass (trunk frame): the trunk's mass, centre of mass and
    /// principal inertias change by the parallel-axis theorem (products of inertia the point
    /// mass adds off the principal axes are neglected: below 1 % of the trunk's inertia for a
    /// few kilograms a few centimetres off), and the model's mass-dependent constants are
    /// recomputed (`mj_setConst`). `0` restores the nominal trunk. Call it before
    /// [`reset`](Self::reset): it overwrites the state. The shared model is never touched.
    pub fn set_payload(&mut self, added_mass: f64, offset_b: &Vector3<f64>) -> Result<(), String> {
        let b = self.model.ids.base_body;
        let (m0, c0, i0, q0) = self.model.nominal_trunk();
        let target_mass = m0 + added_mass;
        if !(added_mass.is_finite() && offset_b.iter().all(|x| x.is_finite()) && target_mass > 0.0)
        {
            return Err(format!(
                "payload of {added_mass} kg at {offset_b:?} m: the trunk's mass must stay > 0 (nominal {m0} kg)"
            ));
        }
        let (mass, com, inertia) = if added_mass == 0.0 {
            (m0, c0, i0)
        } else {
            // principal frame of the nominal trunk inertia
            let r = UnitQuaternion::from_quaternion(Quaternion::new(q0[0], q0[1], q0[2], q0[3]));
            let c_new = c0 + offset_b * (added_mass / target_mass);
            let d_trunk = r.inverse() * (c0 - c_new);
            let d_load = r.inverse() * (c0 + offset_b - c_new);
            let perp = |d: &Vector3<f64>, k: usize| d.norm_squared() - d[k] * d[k];
            let inertia = Vector3::from_fn(|k, _| {
                i0[k] + m0 * perp(&d_trunk, k) + added_mass * perp(&d_load, k)
            });
            if inertia.iter().any(|&x| x.is_nan() || x <= 0.0) {
                return Err(format!(
                    "payload of {added_mass} kg at {offset_b:?} m leaves a trunk inertia that is not positive: {inertia:?}"
                ));
            }
            (target_mass, c_new, inertia)
        };
        let current = {
            let m = self.mj_model();
            // SAFETY: body arrays sized by nbody (3 entries per body for ipos/inertia).
            unsafe { *m.body_mass.add(b) }
        };
        if current == mass && added_mass == 0.0 {
            return Ok(());
        }
        let m = self.model_mut();
        // SAFETY: the model copy is owned by this simulation; body arrays sized by nbody.
        unsafe {
            *m.body_mass.add(b) = mass;
            for k in 0..3 {
                *m.body_ipos.add(3 * b + k) = com[k];
                *m.body_inertia.add(3 * b + k) = inertia[k];
            }
        }
        let m: *mut ffi::mjModel = self.model_mut();
        // SAFETY: model and data of this simulation; mj_setConst recomputes the subtree masses
        // and the other mass-dependent constants at qpos0, using the data as scratch.
        unsafe {
            let d: *mut ffi::mjData = self.mj_data_mut();
            ffi::mj_setConst(m, d);
        }
        Ok(())
    }

    /// The trunk's mass (kg) in this simulation's model.
    pub fn trunk_mass(&self) -> f64 {
        // SAFETY: body_mass has nbody entries.
        unsafe { *self.mj_model().body_mass.add(self.model.ids.base_body) }
    }

    /// Current sliding friction of the floor geom.
    pub fn ground_friction(&self) -> f64 {
        unsafe {
            *self
                .mj_model()
                .geom_friction
                .add(3 * self.model.ids.floor_geom)
        }
    }

    /// Sets a constant external force on the base's centre of mass, world frame (N);
    /// zero removes it.
    pub fn set_base_force_w(&mut self, f_w: &Vector3<f64>) {
        let b = self.model.ids.base_body;
        // SAFETY: xfrc_applied has 6·nbody entries.
        unsafe {
            let d = self.mj_data_mut();
            let x = std::slice::from_raw_parts_mut(d.xfrc_applied.add(6 * b), 6);
            x.copy_from_slice(&[f_w.x, f_w.y, f_w.z, 0.0, 0.0, 0.0]);
        }
    }

    /// The shared model.
    pub fn model(&self) -> &Go2Model {
        &self.model
    }

    /// Simulation time (s).
    pub fn time(&self) -> f64 {
        self.mj_data().time
    }

    /// Resets to a pose: base position, orientation, paper-order joint angles, all velocities
    /// zero; runs `mj_forward` so derived quantities are valid.
    pub fn reset(&mut self, pos_w: &Vector3<f64>, quat_wb: &UnitQuaternion<f64>, q: &[f64; NJ]) {
        let m: *const ffi::mjModel = self.mj_model();
        // SAFETY: data of this model; arrays sized nq=19, nv=18, nu=12.
        unsafe {
            let d: *mut ffi::mjData = self.mj_data_mut();
            ffi::mj_resetData(m, d);
            let qpos = std::slice::from_raw_parts_mut((*d).qpos, 19);
            qpos[0..3].copy_from_slice(pos_w.as_slice());
            let qq = quat_wb.quaternion();
            qpos[3..7].copy_from_slice(&[qq.w, qq.i, qq.j, qq.k]);
            for (j, &qj) in q.iter().enumerate() {
                qpos[self.model.ids.dof_perm[6 + j] + 1] = qj;
            }
            ffi::mj_forward(m, d);
        }
    }

    /// The true state in paper order.
    pub fn state(&self) -> RobotState {
        let mut s = RobotState::default();
        self.read_state(&mut s);
        s
    }

    /// Writes the true state into `out` (allocation-free).
    pub fn read_state(&self, out: &mut RobotState) {
        let d = self.mj_data();
        // SAFETY: arrays sized by the model.
        let (qpos, qvel) = unsafe {
            (
                std::slice::from_raw_parts(d.qpos, 19),
                std::slice::from_raw_parts(d.qvel, 18),
            )
        };
        out.pos_w = Vector3::new(qpos[0], qpos[1], qpos[2]);
        out.quat_wb =
            UnitQuaternion::from_quaternion(Quaternion::new(qpos[3], qpos[4], qpos[5], qpos[6]));
        out.vel_w = Vector3::new(qvel[0], qvel[1], qvel[2]);
        out.omega_b = Vector3::new(qvel[3], qvel[4], qvel[5]);
        for j in 0..NJ {
            let dof = self.model.ids.dof_perm[6 + j];
            out.q[j] = qpos[dof + 1];
            out.qd[j] = qvel[dof];
        }
    }

    /// Turns on MuJoCo's sensor computation for this simulation (its own model copy), so
    /// [`read_sensors`](Self::read_sensors) reads the IMU and encoders; an error when the
    /// model has no such sensors.
    pub fn enable_sensors(&mut self) -> Result<(), crate::ModelError> {
        if self.model.ids.sensors.is_none() {
            return Err(crate::ModelError::Missing(
                "the IMU and encoder sensors of assets/go2/go2.xml (imu_quat, imu_gyro, imu_acc, \
                 <leg>_<joint>_pos/_vel)"
                    .into(),
            ));
        }
        let bit = ffi::mjtDisableBit::mjDSBL_SENSOR as i32;
        if self.mj_model().opt.disableflags & bit != 0 {
            self.model_mut().opt.disableflags &= !bit;
            // SAFETY: data of this model; recomputes derived quantities and the sensors.
            unsafe {
                let m: *const ffi::mjModel = self.mj_model();
                ffi::mj_forward(m, self.mj_data_mut());
            }
        }
        Ok(())
    }

    /// Whether MuJoCo computes this simulation's sensors.
    pub fn sensors_enabled(&self) -> bool {
        self.model.ids.sensors.is_some()
            && self.mj_model().opt.disableflags & ffi::mjtDisableBit::mjDSBL_SENSOR as i32 == 0
    }

    /// Writes the IMU and encoder readings MuJoCo computed at the start of the last physics
    /// step (or at the last reset) into `out`, noise-free, paper joint order; `false` (and
    /// `out` untouched) when sensors are not enabled.
    pub fn read_sensors(&self, out: &mut SensorReadings) -> bool {
        let Some(a) = self.model.ids.sensors.filter(|_| self.sensors_enabled()) else {
            return false;
        };
        let m = self.mj_model();
        // SAFETY: sensordata has nsensordata entries; the addresses were looked up in this model.
        let sd = unsafe {
            std::slice::from_raw_parts(self.mj_data().sensordata, m.nsensordata as usize)
        };
        let v3 = |i: usize| Vector3::new(sd[i], sd[i + 1], sd[i + 2]);
        out.imu_quat_wb = UnitQuaternion::from_quaternion(Quaternion::new(
            sd[a.imu_quat],
            sd[a.imu_quat + 1],
            sd[a.imu_quat + 2],
            sd[a.imu_quat + 3],
        ));
        out.gyro_b = v3(a.imu_gyro);
        out.accel_b = v3(a.imu_acc);
        for j in 0..NJ {
            out.q[j] = sd[a.joint_pos[j]];
            out.qd[j] = sd[a.joint_vel[j]];
        }
        true
    }

    /// Sets the motor commands from paper-order torques, clamped to the actuator limits.
    pub fn set_torques(&mut self, tau: &[f64; NJ]) {
        // SAFETY: ctrl has nu=12 entries.
        unsafe {
            let d = self.mj_data_mut();
            let ctrl = std::slice::from_raw_parts_mut(d.ctrl, 12);
            for (j, &t) in tau.iter().enumerate() {
                let lim = TORQUE_LIMITS[j % 3];
                ctrl[self.model.ids.dof_perm[6 + j] - 6] = if t.is_finite() {
                    t.clamp(-lim, lim)
                } else {
                    0.0
                };
            }
        }
    }

    /// Advances the physics by one 2 ms step.
    pub fn step(&mut self) {
        let t = std::time::Instant::now();
        match &mut self.data {
            SimData::Shared(d) => d.step(),
            SimData::Own(d) => d.step(),
        }
        self.physics_ns += t.elapsed().as_nanos() as u64;
        self.physics_steps += 1;
    }

    /// Applies an instantaneous base-velocity change v⁺ = v⁻ + R_wb Δv_b (paper eq. 10).
    pub fn apply_velocity_change_b(&mut self, dv_b: &Vector3<f64>) {
        let s = self.state();
        let dv_w = s.quat_wb * dv_b;
        // SAFETY: qvel has nv=18 entries.
        unsafe {
            let d = self.mj_data_mut();
            let qvel = std::slice::from_raw_parts_mut(d.qvel, 18);
            qvel[0] += dv_w.x;
            qvel[1] += dv_w.y;
            qvel[2] += dv_w.z;
        }
    }

    /// Applies an instantaneous change of the base's body-frame angular velocity
    /// ω⁺_b = ω⁻_b + Δω_b (rad/s; MuJoCo's free-joint angular velocity is in the body frame).
    pub fn apply_angular_velocity_change_b(&mut self, dw_b: &Vector3<f64>) {
        // SAFETY: qvel has nv=18 entries.
        unsafe {
            let d = self.mj_data_mut();
            let qvel = std::slice::from_raw_parts_mut(d.qvel, 18);
            qvel[3] += dw_b.x;
            qvel[4] += dw_b.y;
            qvel[5] += dw_b.z;
        }
    }

    /// Contact forces on feet, thighs and calves (allocation-free): each contact's force
    /// (`mj_contactForce`, rotated out of the contact frame) summed per geom group.
    pub fn leg_contacts(&self, out: &mut LegContacts) {
        let m = self.mj_model();
        let d = self.mj_data();
        let ids = &self.model.ids;
        let mut foot = [[0.0f64; 3]; 4];
        let mut thigh = [[0.0f64; 3]; 4];
        let mut calf = [[0.0f64; 3]; 4];
        // SAFETY: contact has ncon valid entries; geom_bodyid sized ngeom.
        unsafe {
            for i in 0..d.ncon as usize {
                let c = &*d.contact.add(i);
                let mut f = [0.0f64; 6];
                let mut got = false;
                for (side, &g) in c.geom.iter().enumerate() {
                    let g = g as usize;
                    let body = *m.geom_bodyid.add(g) as usize;
                    let target = if let Some(leg) = ids.foot_geom.iter().position(|&x| x == g) {
                        &mut foot[leg]
                    } else if let Some(leg) = ids.calf_body.iter().position(|&x| x == body) {
                        &mut calf[leg]
                    } else if let Some(leg) = ids.thigh_body.iter().position(|&x| x == body) {
                        &mut thigh[leg]
                    } else {
                        continue;
                    };
                    if !got {
                        ffi::mj_contactForce(m, d, i as i32, &mut f);
                        got = true;
                    }
                    // force on geom2 in the contact frame (rows of `frame`: normal, t1, t2);
                    // geom1 receives the opposite
                    let sign = if side == 1 { 1.0 } else { -1.0 };
                    for k in 0..3 {
                        target[k] += sign
                            * (f[0] * c.frame[k] + f[1] * c.frame[3 + k] + f[2] * c.frame[6 + k]);
                    }
                }
            }
        }
        let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        for leg in 0..4 {
            out.foot_force_z[leg] = foot[leg][2].abs();
            out.thigh_force[leg] = norm(&thigh[leg]);
            out.calf_force[leg] = norm(&calf[leg]);
        }
    }

    /// Sets the base's planar world velocity (v_x, v_y), keeping v_z and the angular velocity
    /// (the joint-space recipe's push: a velocity set, not added).
    pub fn set_base_velocity_xy_w(&mut self, vx: f64, vy: f64) {
        // SAFETY: qvel has nv=18 entries.
        unsafe {
            let d = self.mj_data_mut();
            let qvel = std::slice::from_raw_parts_mut(d.qvel, 18);
            qvel[0] = vx;
            qvel[1] = vy;
        }
    }

    /// Velocity of the whole robot's centre of mass, world frame (m/s): recomputes the derived
    /// quantities at the current state (`mj_forward`, `mj_subtreeVel`). Total linear momentum
    /// is `total_mass()` times it.
    pub fn com_velocity_w(&mut self) -> Vector3<f64> {
        let m: *const ffi::mjModel = self.mj_model();
        // SAFETY: data of this model; subtree_linvel has 3·nbody entries, body 0 (the world)
        // is the subtree of every body.
        unsafe {
            let d: *mut ffi::mjData = self.mj_data_mut();
            ffi::mj_forward(m, d);
            ffi::mj_subtreeVel(m, d);
            let v = std::slice::from_raw_parts((*d).subtree_linvel, 3);
            Vector3::new(v[0], v[1], v[2])
        }
    }

    /// Recomputes the derived quantities (poses, contacts, forces: `mj_forward`) at the current
    /// state without stepping. After [`step`](Self::step) they describe the state before it.
    pub fn forward(&mut self) {
        let m: *const ffi::mjModel = self.mj_model();
        // SAFETY: data of this model.
        unsafe { ffi::mj_forward(m, self.mj_data_mut()) }
    }

    /// World pose of body `body` from the data's `xpos`/`xquat` (valid after
    /// [`reset`](Self::reset) or [`forward`](Self::forward); one step old after a step).
    pub fn body_pose_w(&self, body: usize) -> crate::BodyPose {
        assert!(
            body < self.mj_model().nbody as usize,
            "body {body} is not in the model"
        );
        let d = self.mj_data();
        // SAFETY: xpos/xquat have 3·nbody / 4·nbody entries and body < nbody.
        unsafe {
            let p = d.xpos.add(3 * body);
            let q = d.xquat.add(4 * body);
            crate::BodyPose {
                pos_w: [*p, *p.add(1), *p.add(2)],
                quat_wb: [*q, *q.add(1), *q.add(2), *q.add(3)],
            }
        }
    }

    /// Total normal contact force between the base body's geoms and anything else (N).
    pub fn base_contact_force(&self) -> f64 {
        let m = self.mj_model();
        let d = self.mj_data();
        let base = self.model.ids.base_body as i32;
        let mut total = 0.0;
        // SAFETY: contact has ncon valid entries; geom_bodyid sized ngeom.
        unsafe {
            for i in 0..d.ncon as usize {
                let c = &*d.contact.add(i);
                let b1 = *m.geom_bodyid.add(c.geom[0] as usize);
                let b2 = *m.geom_bodyid.add(c.geom[1] as usize);
                if b1 == base || b2 == base {
                    let mut f = [0.0f64; 6];
                    ffi::mj_contactForce(m, d, i as i32, &mut f);
                    total += f[0].abs();
                }
            }
        }
        total
    }
}
