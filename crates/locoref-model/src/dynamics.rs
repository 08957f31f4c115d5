//! Dynamics quantities for WBIC at the measured state, on a scratch MjData that is never the
//! simulator's.

use crate::Go2Model;
use locoref_control::types::{DynamicsSnapshot, RobotState, NV};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;
use std::cell::RefCell;
use std::sync::Arc;

/// Scratch MjData per thread and model (at most this many models per thread are kept).
const SCRATCH_MODELS: usize = 4;

thread_local! {
    /// (model address, scratch data) pairs of this thread. Each entry holds its model's `Arc`,
    /// so an address cannot be reused by another model while the entry exists.
    static SCRATCH: RefCell<Vec<(usize, MjData<Arc<MjModel>>)>> = const { RefCell::new(Vec::new()) };
}

/// Evaluates M, h, foot positions, Jacobians and J̇q̇ at a given state, running only the
/// pipeline stages these need.
///
/// The evaluation is a pure function of the state, so it runs on a scratch MjData shared by
/// every evaluator of the same model on the calling thread: a pool worker stepping hundreds of
/// environments keeps one scratch data hot in cache instead of one per environment.
#[derive(Debug, Clone)]
pub struct DynamicsEvaluator {
    model: Go2Model,
    full_m: Vec<f64>,
    jacp: Vec<f64>,
    jacr: Vec<f64>,
    bias: Vec<f64>,
}

impl DynamicsEvaluator {
    /// Creates an evaluator for `model`.
    pub fn new(model: &Go2Model) -> Self {
        Self {
            model: model.clone(),
            full_m: vec![0.0; NV * NV],
            jacp: vec![0.0; 3 * NV],
            jacr: vec![0.0; 3 * NV],
            bias: vec![0.0; NV],
        }
    }

    /// Fills `snap` with the dynamics at `state` (paper leg order, see `locoref_control::types`).
    pub fn evaluate(&mut self, state: &RobotState, snap: &mut DynamicsSnapshot) {
        let key = Arc::as_ptr(&self.model.mj) as usize;
        SCRATCH.with(|cell| {
            let mut scratch = cell.borrow_mut();
            let i = match scratch.iter().position(|(k, _)| *k == key) {
                Some(i) => i,
                None => {
                    if scratch.len() == SCRATCH_MODELS {
                        scratch.remove(0);
                    }
                    scratch.push((key, MjData::new(self.model.mj.clone())));
                    scratch.len() - 1
                }
            };
            // SAFETY: exclusive access to this thread's scratch data of this model.
            let d = unsafe { scratch[i].1.ffi_mut() };
            self.evaluate_on(d, state, snap);
        });
    }

    fn evaluate_on(
        &mut self,
        d: &mut ffi::mjData,
        state: &RobotState,
        snap: &mut DynamicsSnapshot,
    ) {
        let ids = &self.model.ids;
        let m = self.model.mj.ffi();
        // SAFETY: `d` is data of this model; all arrays are sized by it (nq=19, nv=18).
        unsafe {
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
                    self.jacr.as_mut_ptr() as *mut _,
                    &p,
                    body,
                );
                for r in 0..3 {
                    for c in 0..NV {
                        snap.foot_jac[leg][(r, c)] = self.jacp[r * NV + perm[c]];
                        snap.calf_rot_jac[leg][(r, c)] = self.jacr[r * NV + perm[c]];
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
