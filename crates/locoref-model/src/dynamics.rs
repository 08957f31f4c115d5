//! Dynamics quantities for WBIC from a controller-owned MjData at the measured state.

use crate::Go2Model;
use locoref_control::types::{DynamicsSnapshot, RobotState, NV};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;
use std::sync::Arc;

/// Evaluates M, h, foot positions, Jacobians and J̇q̇ at a given state on its own MjData
/// (never the simulator's), running only the pipeline stages these need.
#[derive(Debug, Clone)]
pub struct DynamicsEvaluator {
    model: Go2Model,
    data: MjData<Arc<MjModel>>,
    full_m: Vec<f64>,
    jacp: Vec<f64>,
    bias: Vec<f64>,
}

impl DynamicsEvaluator {
    /// Creates an evaluator with its own MjData.
    pub fn new(model: &Go2Model) -> Self {
        let data = MjData::new(model.mj.clone());
        Self {
            model: model.clone(),
            data,
            full_m: vec![0.0; NV * NV],
            jacp: vec![0.0; 3 * NV],
            bias: vec![0.0; NV],
        }
    }

    /// Fills `snap` with the dynamics at `state` (paper leg order, see `locoref_control::types`).
    pub fn evaluate(&mut self, state: &RobotState, snap: &mut DynamicsSnapshot) {
        let ids = &self.model.ids;
        let m = self.model.mj.ffi();
        // SAFETY: the data belongs to this model; all arrays are sized by it (nq=19, nv=18).
        unsafe {
            let d = self.data.ffi_mut();
            let qpos = std::slice::from_raw_parts_mut(d.qpos, 19);
            let qvel = std::slice::from_raw_parts_mut(d.qvel, NV);
            qpos[0..3].copy_from_slice(state.pos_w.as_slice());
            let q = state.quat_wb.quaternion();
            qpos[3] = q.w;
            qpos[4] = q.i;
            qpos[5] = q.j;
            qpos[6] = q.k;
            qvel[0..3].copy_from_slice(state.vel_w.as_slice());
            qvel[3..6].copy_from_slice(state.omega_b.as_slice());
            for j in 0..12 {
                let dof = ids.dof_perm[6 + j];
                qpos[dof + 1] = state.q[j];
                qvel[dof] = state.qd[j];
            }
            let d: *mut ffi::mjData = d;
            ffi::mj_kinematics(m, d);
            ffi::mj_comPos(m, d);
            ffi::mj_makeM(m, d);
            ffi::mj_comVel(m, d);
            ffi::mj_rne(m, d, 0, self.bias.as_mut_ptr());
            ffi::mj_fullM(m, d, self.full_m.as_mut_ptr());
            let perm = &ids.dof_perm;
            for r in 0..NV {
                for c in 0..NV {
                    snap.mass_matrix[(r, c)] = self.full_m[perm[r] * NV + perm[c]];
                }
                snap.bias[r] = self.bias[perm[r]];
            }
            for j in 0..12 {
                snap.bias[6 + j] += self.model.joint_damping[j] * state.qd[j];
            }
            let site_xpos = std::slice::from_raw_parts((*d).site_xpos, 3 * m.nsite as usize);
            for leg in 0..4 {
                let s = ids.foot_site[leg];
                let p = [site_xpos[3 * s], site_xpos[3 * s + 1], site_xpos[3 * s + 2]];
                snap.foot_pos_w[leg] = nalgebra::Vector3::new(p[0], p[1], p[2]);
                let body = ids.calf_body[leg] as i32;
                ffi::mj_jac(
                    m,
                    d,
                    self.jacp.as_mut_ptr() as *mut _,
                    std::ptr::null_mut(),
                    &p,
                    body,
                );
                for r in 0..3 {
                    for c in 0..NV {
                        snap.foot_jac[leg][(r, c)] = self.jacp[r * NV + perm[c]];
                    }
                }
                ffi::mj_jacDot(
                    m,
                    d,
                    self.jacp.as_mut_ptr() as *mut _,
                    std::ptr::null_mut(),
                    &p,
                    body,
                );
                let mut jd = nalgebra::Vector3::zeros();
                for r in 0..3 {
                    for c in 0..NV {
                        jd[r] += self.jacp[r * NV + c] * qvel[c];
                    }
                }
                snap.foot_jdot_qdot[leg] = jd;
            }
        }
    }
}
