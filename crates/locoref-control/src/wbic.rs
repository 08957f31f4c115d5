//! Whole-body impulse control (paper Sec. II-E, eq. 7–9; Kim et al. 2019).
//!
//! Four passes over a [`DynamicsSnapshot`]: (1) kinematic null-space task pass for Δq and q̇_cmd,
//! (2) dynamically consistent acceleration pass for q̈_cmd, (3) the QP over floating-base
//! acceleration and reaction-force corrections under the floating-base equality and a friction
//! pyramid, (4) feed-forward torques plus joint PD, clamped to the actuator limits — in
//! [`Wbic::update`] the functions `kinematic_pass`, `dynamic_pass`, `force_pass` and
//! `torque_pass`.
//!
//! All references here are in the world frame. Allocation-free after [`Wbic::new`].

use crate::linalg::{add_mul, floating_base_inverse, masked_pinv, mul, weighted_pinv};
use crate::types::{DynamicsSnapshot, Jac3, MatV, RobotState, VecV, NJ, NLEGS, NV};
use locoref_qp::QpSolver;
use nalgebra::SVector;
use nalgebra::{Matrix3, Rotation3, SMatrix, Vector3};
use serde::{Deserialize, Serialize};

/// WBIC gains, QP weights and limits. Reference values: MIT Mini Cheetah (Kim et al. 2019,
/// "Highly Dynamic Quadruped Locomotion via Whole-Body Impulse Control and Model Predictive
/// Control", arXiv:1909.06586); the Go2 tuning is documented per field, the deviations in
/// `docs/design.md` ("WBIC choices").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WbicConfig {
    /// Body-position task Kp (1/s²), x y z.
    pub kp_body_pos: [f64; 3],
    /// Body-position task Kd (1/s).
    pub kd_body_pos: [f64; 3],
    /// Body-orientation task Kp (1/s²), roll pitch yaw axes (world).
    pub kp_body_ori: [f64; 3],
    /// Body-orientation task Kd (1/s).
    pub kd_body_ori: [f64; 3],
    /// Swing-foot task Kp (1/s²).
    pub kp_swing: [f64; 3],
    /// Swing-foot task Kd (1/s).
    pub kd_swing: [f64; 3],
    /// QP weight on the floating-base acceleration correction δ_f (Q1, per row).
    pub w_floating_base: [f64; 6],
    /// QP weight on the reaction-force correction δ_r (Q2).
    pub w_force: f64,
    /// Friction-pyramid coefficient μ.
    pub mu: f64,
    /// Upper bound on each stance foot's normal force (N).
    pub f_max: f64,
    /// Joint PD stiffness Kp per joint type [abduction, hip, knee] (N·m/rad), stance legs.
    pub kp_joint_stance: [f64; 3],
    /// Joint PD damping Kd per joint type (N·m·s/rad), stance legs.
    pub kd_joint_stance: [f64; 3],
    /// Joint PD stiffness per joint type, swing legs.
    pub kp_joint_swing: [f64; 3],
    /// Joint PD damping per joint type, swing legs.
    pub kd_joint_swing: [f64; 3],
    /// Actuator torque limits per joint type (N·m).
    pub torque_limit: [f64; 3],
    /// Eigenvalue threshold of the thresholded pseudo-inverses (σ² for σ < 1e-3).
    pub pinv_threshold: f64,
}

impl Default for WbicConfig {
    fn default() -> Self {
        Self {
            kp_body_pos: [100.0, 100.0, 100.0],
            kd_body_pos: [10.0, 10.0, 10.0],
            kp_body_ori: [100.0, 100.0, 100.0],
            kd_body_ori: [10.0, 10.0, 10.0],
            kp_swing: [500.0, 500.0, 500.0],
            kd_swing: [10.0, 10.0, 10.0],
            w_floating_base: [1000.0; 6],
            w_force: 1.0,
            mu: 0.45,
            f_max: 500.0,
            kp_joint_stance: [3.0, 3.0, 3.0],
            kd_joint_stance: [1.0, 0.2, 0.2],
            kp_joint_swing: [3.0, 3.0, 3.0],
            kd_joint_swing: [1.0, 0.2, 0.2],
            torque_limit: [23.7, 23.7, 45.43],
            pinv_threshold: 1e-6,
        }
    }
}

/// Motion and force targets of one WBIC update, all in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WbicTargets {
    /// Scheduled stance legs (contact set C).
    pub contact: [bool; NLEGS],
    /// Desired reaction forces f_des (N), world frame; used for stance legs only.
    pub f_des_w: [Vector3<f64>; NLEGS],
    /// Desired base-origin position (m).
    pub body_pos_w: Vector3<f64>,
    /// Desired base linear velocity (m/s).
    pub body_vel_w: Vector3<f64>,
    /// Feed-forward base linear acceleration (m/s²).
    pub body_acc_w: Vector3<f64>,
    /// Desired base orientation (body to world).
    pub body_rot_w: Rotation3<f64>,
    /// Desired base angular velocity, world frame (rad/s).
    pub body_omega_w: Vector3<f64>,
    /// Feed-forward base angular acceleration, world frame (rad/s²).
    pub body_omegadot_w: Vector3<f64>,
    /// Swing-foot position targets (foot centre), used for swing legs.
    pub swing_pos_w: [Vector3<f64>; NLEGS],
    /// Swing-foot velocity targets.
    pub swing_vel_w: [Vector3<f64>; NLEGS],
    /// Swing-foot acceleration feed-forward.
    pub swing_acc_w: [Vector3<f64>; NLEGS],
}

impl Default for WbicTargets {
    fn default() -> Self {
        Self {
            contact: [true; NLEGS],
            f_des_w: [Vector3::zeros(); NLEGS],
            body_pos_w: Vector3::zeros(),
            body_vel_w: Vector3::zeros(),
            body_acc_w: Vector3::zeros(),
            body_rot_w: Rotation3::identity(),
            body_omega_w: Vector3::zeros(),
            body_omegadot_w: Vector3::zeros(),
            swing_pos_w: [Vector3::zeros(); NLEGS],
            swing_vel_w: [Vector3::zeros(); NLEGS],
            swing_acc_w: [Vector3::zeros(); NLEGS],
        }
    }
}

/// The result of one WBIC update.
#[derive(Debug, Clone, PartialEq)]
pub struct WbicOutput {
    /// Commanded joint torques τ_cmd after PD and clamping (N·m), paper leg order.
    pub tau: [f64; NJ],
    /// Feed-forward torques τ_ff (N·m).
    pub tau_ff: [f64; NJ],
    /// Joint position targets q_j,des (rad).
    pub q_des: [f64; NJ],
    /// Joint velocity targets q̇_j,des (rad/s).
    pub qd_des: [f64; NJ],
    /// Optimized generalized acceleration q̈* = q̈ + [δ_f; 0].
    pub qdd: VecV,
    /// Optimized reaction forces f* = f_des + δ_r (N), world frame; zero for swing legs.
    pub f_w: [Vector3<f64>; NLEGS],
    /// Whether the QP solved (false: the desired forces were used uncorrected).
    pub qp_ok: bool,
    /// Whether any torque hit its actuator limit.
    pub saturated: bool,
}

impl Default for WbicOutput {
    fn default() -> Self {
        Self {
            tau: [0.0; NJ],
            tau_ff: [0.0; NJ],
            q_des: [0.0; NJ],
            qd_des: [0.0; NJ],
            qdd: VecV::zeros(),
            f_w: [Vector3::zeros(); NLEGS],
            qp_ok: true,
            saturated: false,
        }
    }
}

const NC: usize = 3 * NLEGS;
/// Maximum QP size: 3 force variables and 6 inequality rows (pyramid + f_max) per stance foot.
const ROWS_PER_FOOT: usize = 6;

/// Whole-body impulse controller with preallocated workspaces.
#[derive(Debug, Clone)]
pub struct Wbic {
    cfg: WbicConfig,
    qp: ForceQp,
    out: WbicOutput,
}

/// Pass 3's QP over the stance feet's force corrections δ_r, preallocated for four feet:
/// minimize ½ xᵀ G x + aᵀ x subject to C x ≥ d.
#[derive(Debug, Clone)]
struct ForceQp {
    solver: QpSolver,
    g: [f64; NC * NC],
    a: [f64; NC],
    c: [f64; ROWS_PER_FOOT * NLEGS * NC],
    d: [f64; ROWS_PER_FOOT * NLEGS],
    x: [f64; NC],
}

/// What every pass reads: the configuration, the measured state, the dynamics, the targets.
struct PassContext<'a> {
    cfg: &'a WbicConfig,
    state: &'a RobotState,
    snap: &'a DynamicsSnapshot,
    t: &'a WbicTargets,
    /// M⁻¹ (floating base).
    minv: &'a MatV,
    /// Swing legs (their tasks come last; the last task leaves the null space alone).
    n_swing: usize,
}

/// The body tasks' Jacobians and errors, shared by the kinematic and the dynamic pass.
struct BodyTasks {
    /// Body orientation: world angular velocity.
    j_ori: Jac3,
    /// Body position.
    j_pos: Jac3,
    e_ori: Vector3<f64>,
    e_pos: Vector3<f64>,
    omega_w: Vector3<f64>,
}

/// Non-zero columns of the body-orientation and body-position task Jacobians.
const ORI_COLS: [usize; 3] = [3, 4, 5];
const POS_COLS: [usize; 3] = [0, 1, 2];

/// Non-zero columns of leg `leg`'s foot Jacobian: the base and the leg's three joints.
fn foot_cols(leg: usize) -> [usize; 9] {
    [0, 1, 2, 3, 4, 5, 6 + 3 * leg, 7 + 3 * leg, 8 + 3 * leg]
}

/// Pass 3's result: the floating-base acceleration correction δ_f and the optimized forces.
struct ContactForces {
    delta_f: nalgebra::Vector6<f64>,
    f_opt: [Vector3<f64>; NLEGS],
    qp_ok: bool,
}

impl Wbic {
    /// Creates a controller with the given configuration.
    pub fn new(cfg: WbicConfig) -> Self {
        Self {
            cfg,
            qp: ForceQp {
                solver: QpSolver::new(NC, 0, ROWS_PER_FOOT * NLEGS),
                g: [0.0; NC * NC],
                a: [0.0; NC],
                c: [0.0; ROWS_PER_FOOT * NLEGS * NC],
                d: [0.0; ROWS_PER_FOOT * NLEGS],
                x: [0.0; NC],
            },
            out: WbicOutput::default(),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &WbicConfig {
        &self.cfg
    }

    /// The last output.
    pub fn output(&self) -> &WbicOutput {
        &self.out
    }

    /// Runs the four WBIC passes for one 2 ms tick and returns the torque command.
    pub fn update(
        &mut self,
        state: &RobotState,
        snap: &DynamicsSnapshot,
        t: &WbicTargets,
    ) -> &WbicOutput {
        let th = self.cfg.pinv_threshold;
        let r_wb: Matrix3<f64> = state.quat_wb.to_rotation_matrix().into_inner();

        let n_contact = t.contact.iter().filter(|&&c| c).count();
        let n_swing = NLEGS - n_contact;
        let minv = &match floating_base_inverse(&snap.mass_matrix) {
            Some(minv) => minv,
            None => return self.fail_safe(state),
        };

        // Contact projections, on the stance rows only (const-size dispatch, no padding):
        // pass 1 N_0 = I − J_c⁺ J_c; pass 2 q̈_0 = J̄_c (−J̇_c q̇), N_0 = I − J̄_c J_c.
        let (mut n, mut qdd, mut n_dyn) = match n_contact {
            0 => (MatV::identity(), VecV::zeros(), MatV::identity()),
            1 => contact_projections::<3>(snap, &t.contact, minv, th),
            2 => contact_projections::<6>(snap, &t.contact, minv, th),
            3 => contact_projections::<9>(snap, &t.contact, minv, th),
            _ => contact_projections::<12>(snap, &t.contact, minv, th),
        };
        let ctx = PassContext {
            cfg: &self.cfg,
            state,
            snap,
            t,
            minv,
            n_swing,
        };
        let tasks = BodyTasks::new(state, t, r_wb);
        let (dq, qd_cmd) = kinematic_pass(&ctx, &tasks, &mut n);
        dynamic_pass(&ctx, &tasks, &mut qdd, &mut n_dyn);
        let Some(forces) = force_pass(&ctx, &mut self.qp, &qdd, n_contact) else {
            return self.fail_safe(state);
        };
        torque_pass(&ctx, &qdd, &dq, &qd_cmd, &forces, &mut self.out);
        &self.out
    }

    /// Output used when the dynamics are degenerate (non-SPD mass matrix): joint damping only.
    fn fail_safe(&mut self, state: &RobotState) -> &WbicOutput {
        let out = &mut self.out;
        for j in 0..NJ {
            let kind = j % 3;
            let lim = self.cfg.torque_limit[kind];
            let tau = (-self.cfg.kd_joint_stance[kind] * state.qd[j]).clamp(-lim, lim);
            out.tau[j] = if tau.is_finite() { tau } else { 0.0 };
            out.tau_ff[j] = 0.0;
            out.q_des[j] = state.q[j];
            out.qd_des[j] = 0.0;
        }
        out.qp_ok = false;
        &self.out
    }
}

impl BodyTasks {
    /// The body tasks of `t` at `state` (`r_wb`: the body's rotation).
    fn new(state: &RobotState, t: &WbicTargets, r_wb: Matrix3<f64>) -> Self {
        let mut j_ori = Jac3::zeros();
        j_ori.fixed_view_mut::<3, 3>(0, 3).copy_from(&r_wb);
        let mut j_pos = Jac3::zeros();
        j_pos
            .fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        let rot_now = Rotation3::from_matrix_unchecked(r_wb);
        Self {
            j_ori,
            j_pos,
            e_ori: (t.body_rot_w * rot_now.transpose()).scaled_axis(),
            e_pos: t.body_pos_w - state.pos_w,
            omega_w: r_wb * state.omega_b,
        }
    }
}

/// Pass 1, kinematic: body orientation, body position, then the swing feet, each in the null
/// space of the ones before (`n`, starting from the contact null space); Δq and q̇_cmd.
fn kinematic_pass(ctx: &PassContext<'_>, b: &BodyTasks, n: &mut MatV) -> (VecV, VecV) {
    let (t, snap, th, n_swing) = (ctx.t, ctx.snap, ctx.cfg.pinv_threshold, ctx.n_swing);
    let mut dq = VecV::zeros();
    let mut qd_cmd = VecV::zeros();
    let mut kin_task = |j: &Jac3,
                        cols: &[usize],
                        e: &Vector3<f64>,
                        xd: &Vector3<f64>,
                        n: &mut MatV,
                        last: bool| {
        let j_pre = mul_sparse(j, cols, n);
        let p = weighted_pinv(&j_pre, None, th);
        dq += p * (e - j * dq);
        qd_cmd += p * (xd - j * qd_cmd);
        if !last {
            add_mul(n, -1.0, &p, &j_pre);
        }
    };
    kin_task(
        &b.j_ori,
        &ORI_COLS,
        &b.e_ori,
        &t.body_omega_w,
        &mut *n,
        false,
    );
    kin_task(
        &b.j_pos,
        &POS_COLS,
        &b.e_pos,
        &t.body_vel_w,
        &mut *n,
        n_swing == 0,
    );
    let mut seen = 0;
    for leg in 0..NLEGS {
        if !t.contact[leg] {
            seen += 1;
            let e = t.swing_pos_w[leg] - snap.foot_pos_w[leg];
            kin_task(
                &snap.foot_jac[leg],
                &foot_cols(leg),
                &e,
                &t.swing_vel_w[leg],
                &mut *n,
                seen == n_swing,
            );
        }
    }
    (dq, qd_cmd)
}

/// Pass 2, dynamically consistent accelerations: the same task order with PD accelerations,
/// added to `qdd` (the contact-consistent acceleration) in the null space `n_dyn`.
fn dynamic_pass(ctx: &PassContext<'_>, b: &BodyTasks, qdd: &mut VecV, n_dyn: &mut MatV) {
    let (cfg, state, snap, t, minv, n_swing) =
        (ctx.cfg, ctx.state, ctx.snap, ctx.t, ctx.minv, ctx.n_swing);
    let th = cfg.pinv_threshold;
    let qdot = state.generalized_velocity();
    let mut dyn_task = |j: &Jac3,
                        cols: &[usize],
                        xdd_cmd: Vector3<f64>,
                        jdqd: &Vector3<f64>,
                        n: &mut MatV,
                        last: bool| {
        let j_pre = mul_sparse(j, cols, n);
        let jbar = weighted_pinv(&j_pre, Some(minv), th);
        *qdd += jbar * (xdd_cmd - jdqd - j * *qdd);
        if !last {
            let n_jbar = mul(n, &jbar);
            add_mul(n, -1.0, &n_jbar, &j_pre);
        }
    };
    let zero3 = Vector3::zeros();
    let kp = |g: &[f64; 3], e: &Vector3<f64>| Vector3::new(g[0] * e.x, g[1] * e.y, g[2] * e.z);
    let xdd_ori = t.body_omegadot_w
        + kp(&cfg.kp_body_ori, &b.e_ori)
        + kp(&cfg.kd_body_ori, &(t.body_omega_w - b.omega_w));
    let xdd_pos = t.body_acc_w
        + kp(&cfg.kp_body_pos, &b.e_pos)
        + kp(&cfg.kd_body_pos, &(t.body_vel_w - state.vel_w));
    dyn_task(&b.j_ori, &ORI_COLS, xdd_ori, &zero3, &mut *n_dyn, false);
    dyn_task(
        &b.j_pos,
        &POS_COLS,
        xdd_pos,
        &zero3,
        &mut *n_dyn,
        n_swing == 0,
    );
    let mut seen = 0;
    for leg in 0..NLEGS {
        if !t.contact[leg] {
            seen += 1;
            let jf = &snap.foot_jac[leg];
            let e = t.swing_pos_w[leg] - snap.foot_pos_w[leg];
            let v = jf * qdot;
            let xdd = t.swing_acc_w[leg]
                + kp(&cfg.kp_swing, &e)
                + kp(&cfg.kd_swing, &(t.swing_vel_w[leg] - v));
            dyn_task(
                jf,
                &foot_cols(leg),
                xdd,
                &snap.foot_jdot_qdot[leg],
                &mut *n_dyn,
                seen == n_swing,
            );
        }
    }
}

impl ForceQp {
    /// Writes the stance feet's friction-pyramid and f_max rows on f = f_des + δ_r as
    /// C δ_r ≥ d (`nvar` columns); returns the number of rows.
    fn friction_rows(
        &mut self,
        cfg: &WbicConfig,
        t: &WbicTargets,
        f_des: &[Vector3<f64>; NLEGS],
        nvar: usize,
    ) -> usize {
        let mut rows = 0;
        let mu = cfg.mu;
        let mut var = 0;
        for leg in 0..NLEGS {
            if !t.contact[leg] {
                continue;
            }
            let fd = f_des[leg];
            // Each row: coefficients (cx, cy, cz) on (δx, δy, δz), rhs = -(c · f_des) (+ bound).
            let rowdefs: [([f64; 3], f64); ROWS_PER_FOOT] = [
                ([0.0, 0.0, 1.0], 0.0),
                ([-1.0, 0.0, mu], 0.0),
                ([1.0, 0.0, mu], 0.0),
                ([0.0, -1.0, mu], 0.0),
                ([0.0, 1.0, mu], 0.0),
                ([0.0, 0.0, -1.0], -cfg.f_max),
            ];
            for (coef, bound) in rowdefs.iter() {
                let row = &mut self.c[rows * nvar..(rows + 1) * nvar];
                row.fill(0.0);
                row[var..var + 3].copy_from_slice(coef);
                self.d[rows] = bound - (coef[0] * fd.x + coef[1] * fd.y + coef[2] * fd.z);
                rows += 1;
            }
            var += 3;
        }
        rows
    }
}

/// Pass 3, the QP over δ_f (eliminated through the floating-base equation) and δ_r under the
/// friction pyramid and f_max; `None` when M_ff is not positive definite.
fn force_pass(
    ctx: &PassContext<'_>,
    qp: &mut ForceQp,
    qdd: &VecV,
    n_contact: usize,
) -> Option<ContactForces> {
    let (cfg, snap, t) = (ctx.cfg, ctx.snap, ctx.t);
    // Floating-base rows: M_ff δ_f = J_cfᵀ (f_des + δ_r) − (M_f q̈ + h_f) ⇒ δ_f = B δ_r + b0.
    let m = &snap.mass_matrix;
    let m_ff = m.fixed_view::<6, 6>(0, 0).into_owned();
    let m_ff_inv = match m_ff.cholesky() {
        Some(ch) => ch.inverse(),
        None => return None,
    };
    let mut f_des = [Vector3::zeros(); NLEGS];
    for leg in 0..NLEGS {
        if t.contact[leg] {
            f_des[leg] = t.f_des_w[leg];
        }
    }
    let mf_qdd_h = (m * qdd + snap.bias).fixed_rows::<6>(0).into_owned();
    let mut jcf_t_fdes = nalgebra::Vector6::<f64>::zeros();
    for leg in 0..NLEGS {
        if t.contact[leg] {
            let jf = snap.foot_jac[leg].fixed_view::<3, 6>(0, 0);
            jcf_t_fdes += jf.transpose() * f_des[leg];
        }
    }
    let b0 = m_ff_inv * (jcf_t_fdes - mf_qdd_h);
    let mut delta_f = b0;
    let mut f_opt = f_des;
    let mut qp_ok = true;
    if n_contact > 0 {
        // Columns of B for the stance legs only: B_k = M_ff⁻¹ J_cf,kᵀ (6×3 per leg).
        let mut bmat = SMatrix::<f64, 6, NC>::zeros();
        let mut col = 0;
        for leg in 0..NLEGS {
            if t.contact[leg] {
                let jf = snap.foot_jac[leg].fixed_view::<3, 6>(0, 0);
                bmat.fixed_columns_mut::<3>(col)
                    .copy_from(&(m_ff_inv * jf.transpose()));
                col += 3;
            }
        }
        let nvar = col;
        let q1 = nalgebra::Matrix6::<f64>::from_diagonal(&nalgebra::Vector6::from_column_slice(
            &cfg.w_floating_base,
        ));
        // G = 2(BᵀQ1B + Q2), a = 2BᵀQ1 b0.
        let btq1 = bmat.transpose() * q1;
        let g_full = btq1 * bmat;
        let a_full = btq1 * b0;
        for r in 0..nvar {
            for c in 0..nvar {
                qp.g[r * nvar + c] =
                    2.0 * (g_full[(r, c)] + if r == c { cfg.w_force } else { 0.0 });
            }
            qp.a[r] = 2.0 * a_full[r];
        }
        // Inequalities on f = f_des + δ_r, written C δ_r ≥ d.
        let rows = qp.friction_rows(cfg, t, &f_des, nvar);
        let res = qp.solver.solve(
            &qp.g[..nvar * nvar],
            &qp.a[..nvar],
            &[],
            &[],
            &qp.c[..rows * nvar],
            &qp.d[..rows],
            &mut qp.x[..nvar],
        );
        match res {
            Ok(_) => {}
            Err(_) => {
                qp_ok = false;
                qp.x[..nvar].fill(0.0);
            }
        }
        let mut var = 0;
        let mut dr = SMatrix::<f64, NC, 1>::zeros();
        for leg in 0..NLEGS {
            if t.contact[leg] {
                let d = Vector3::new(qp.x[var], qp.x[var + 1], qp.x[var + 2]);
                f_opt[leg] = f_des[leg] + d;
                dr.fixed_rows_mut::<3>(var).copy_from(&d);
                var += 3;
            }
        }
        delta_f = bmat * dr + b0;
    }
    Some(ContactForces {
        delta_f,
        f_opt,
        qp_ok,
    })
}

/// Pass 4, torques: τ_ff from the optimized accelerations and forces, plus joint PD toward
/// q + Δq and q̇_cmd, clamped to the actuator limits, into `out`.
fn torque_pass(
    ctx: &PassContext<'_>,
    qdd: &VecV,
    dq: &VecV,
    qd_cmd: &VecV,
    forces: &ContactForces,
    out: &mut WbicOutput,
) {
    let (cfg, state, snap, t) = (ctx.cfg, ctx.state, ctx.snap, ctx.t);
    let ContactForces {
        delta_f,
        f_opt,
        qp_ok,
    } = forces;
    let m = &snap.mass_matrix;
    let mut qdd_star = *qdd;
    for i in 0..6 {
        qdd_star[i] += delta_f[i];
    }
    let mut gen_force = m * qdd_star + snap.bias;
    for leg in 0..NLEGS {
        if t.contact[leg] {
            gen_force -= snap.foot_jac[leg].transpose() * f_opt[leg];
        }
    }
    out.saturated = false;
    for j in 0..NJ {
        let leg = j / 3;
        let kind = j % 3;
        let (kpj, kdj) = if t.contact[leg] {
            (cfg.kp_joint_stance[kind], cfg.kd_joint_stance[kind])
        } else {
            (cfg.kp_joint_swing[kind], cfg.kd_joint_swing[kind])
        };
        let tau_ff = gen_force[6 + j];
        let q_des = state.q[j] + dq[6 + j];
        let qd_des = qd_cmd[6 + j];
        let tau = tau_ff + kpj * (q_des - state.q[j]) + kdj * (qd_des - state.qd[j]);
        let lim = cfg.torque_limit[kind];
        let clamped = tau.clamp(-lim, lim);
        out.saturated |= clamped != tau;
        out.tau[j] = if clamped.is_finite() { clamped } else { 0.0 };
        out.tau_ff[j] = tau_ff;
        out.q_des[j] = q_des;
        out.qd_des[j] = qd_des;
    }
    out.qdd = qdd_star;
    for leg in 0..NLEGS {
        out.f_w[leg] = if t.contact[leg] {
            f_opt[leg]
        } else {
            Vector3::zeros()
        };
    }
    out.qp_ok = *qp_ok;
}

/// Contact projections for `K = 3·n_contact` stance rows: the kinematic null space
/// `I − J_c⁺ J_c`, the contact-consistent acceleration `J̄_c (−J̇_c q̇)` and the dynamically
/// consistent null space `I − J̄_c J_c`.
fn contact_projections<const K: usize>(
    snap: &DynamicsSnapshot,
    contact: &[bool; NLEGS],
    minv: &MatV,
    th: f64,
) -> (MatV, VecV, MatV) {
    let mut jc = SMatrix::<f64, K, NV>::zeros();
    let mut jdqd = SVector::<f64, K>::zeros();
    let mut r = 0;
    for leg in 0..NLEGS {
        if contact[leg] && r + 3 <= K {
            jc.fixed_rows_mut::<3>(r).copy_from(&snap.foot_jac[leg]);
            jdqd.fixed_rows_mut::<3>(r)
                .copy_from(&snap.foot_jdot_qdot[leg]);
            r += 3;
        }
    }
    let all = [true; K];
    let p = masked_pinv(&jc, None, &all, th);
    let mut n_kin = MatV::identity();
    add_mul(&mut n_kin, -1.0, &p, &jc);
    let pbar = masked_pinv(&jc, Some(minv), &all, th);
    let qdd = pbar * (-jdqd);
    let mut n_dyn = MatV::identity();
    add_mul(&mut n_dyn, -1.0, &pbar, &jc);
    (n_kin, qdd, n_dyn)
}

/// `j · n` summing only over the listed (non-zero) columns of `j`: the base block `0..6` of
/// `cols` is contiguous, so it is done as one small dense product.
fn mul_sparse(j: &Jac3, cols: &[usize], n: &MatV) -> Jac3 {
    match cols {
        [0, 1, 2] => j.fixed_columns::<3>(0) * n.fixed_rows::<3>(0),
        [3, 4, 5] => j.fixed_columns::<3>(3) * n.fixed_rows::<3>(3),
        [0, 1, 2, 3, 4, 5, rest @ ..] => {
            let mut out = j.fixed_columns::<6>(0) * n.fixed_rows::<6>(0);
            for &c in rest {
                out += j.column(c) * n.row(c);
            }
            out
        }
        _ => {
            let mut out = Jac3::zeros();
            for &c in cols {
                out += j.column(c) * n.row(c);
            }
            out
        }
    }
}
