//! Contact and solver settings of the simulated plant (`[physics]`): the MuJoCo options the
//! paper leaves open. The defaults are the compiled values of `assets/go2/go2.xml` (MuJoCo
//! Menagerie's Go2 settings: elliptic cones, impratio 100, condim-6 feet, Newton), so the
//! default configuration changes nothing; other values trade contact fidelity for speed.

use mujoco_rs::mujoco_c as ffi;
use serde::{Deserialize, Serialize};

/// Friction-cone model of the contact constraints (MuJoCo `opt.cone`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cone {
    /// Pyramidal approximation (2·(condim−1) edges per contact).
    Pyramidal,
    /// Exact elliptic cone.
    Elliptic,
}

/// Constraint solver (MuJoCo `opt.solver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Solver {
    /// Projected Gauss–Seidel.
    Pgs,
    /// Conjugate gradient.
    Cg,
    /// Newton.
    Newton,
}

/// The simulator's contact and solver options, applied to each environment's model copy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Friction-cone model.
    pub cone: Cone,
    /// Ratio of frictional to normal constraint impedance (MuJoCo `opt.impratio`, ≥ 1 in practice).
    pub impratio: f64,
    /// Contact dimensionality of the feet: 1 frictionless, 3 sliding, 4 + torsional, 6 + rolling.
    pub foot_condim: i32,
    /// Constraint solver.
    pub solver: Solver,
    /// Maximum solver iterations.
    pub iterations: i32,
    /// Maximum line-search iterations (CG and Newton).
    pub ls_iterations: i32,
    /// Solver tolerance on the relative cost improvement (0 runs all iterations).
    pub tolerance: f64,
    /// Viscous damping of the 12 leg joints (N·m·s/rad; MJCF `joint damping`, Menagerie's 2).
    pub joint_damping: f64,
    /// Dry friction of the 12 leg joints (N·m; MJCF `frictionloss`, Menagerie's 0.2).
    pub joint_frictionloss: f64,
    /// Rotor inertia added to the 12 leg joints (kg·m²; MJCF `armature`, Menagerie's 0.01).
    pub joint_armature: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            cone: Cone::Elliptic,
            impratio: 100.0,
            foot_condim: 6,
            solver: Solver::Newton,
            iterations: 100,
            ls_iterations: 50,
            tolerance: 1e-8,
            joint_damping: 2.0,
            joint_frictionloss: 0.2,
            joint_armature: 0.01,
        }
    }
}

impl PhysicsConfig {
    /// Checks the values; the error names the offending key.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.impratio.is_finite() && self.impratio > 0.0) {
            return Err(format!(
                "physics.impratio must be finite and > 0, got {}",
                self.impratio
            ));
        }
        if ![1, 3, 4, 6].contains(&self.foot_condim) {
            return Err(format!(
                "physics.foot_condim must be 1, 3, 4 or 6, got {}",
                self.foot_condim
            ));
        }
        if self.iterations < 1 || self.ls_iterations < 1 {
            return Err(format!(
                "physics.iterations and physics.ls_iterations must be at least 1, got {} and {}",
                self.iterations, self.ls_iterations
            ));
        }
        for (name, v) in [
            ("joint_damping", self.joint_damping),
            ("joint_frictionloss", self.joint_frictionloss),
            ("joint_armature", self.joint_armature),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("physics.{name} must be finite and >= 0, got {v}"));
            }
        }
        if !(self.tolerance.is_finite() && self.tolerance >= 0.0) {
            return Err(format!(
                "physics.tolerance must be finite and >= 0, got {}",
                self.tolerance
            ));
        }
        Ok(())
    }

    /// Writes these options into a compiled model; `foot_geoms` are the four foot geom ids.
    ///
    /// # Safety
    /// `m` must be a valid model whose geom arrays contain every id in `foot_geoms`.
    pub(crate) unsafe fn apply(&self, m: &mut ffi::mjModel, foot_geoms: &[usize; 4]) {
        m.opt.cone = match self.cone {
            Cone::Pyramidal => ffi::mjtCone::mjCONE_PYRAMIDAL as i32,
            Cone::Elliptic => ffi::mjtCone::mjCONE_ELLIPTIC as i32,
        };
        m.opt.solver = match self.solver {
            Solver::Pgs => ffi::mjtSolver::mjSOL_PGS as i32,
            Solver::Cg => ffi::mjtSolver::mjSOL_CG as i32,
            Solver::Newton => ffi::mjtSolver::mjSOL_NEWTON as i32,
        };
        m.opt.impratio = self.impratio;
        m.opt.iterations = self.iterations;
        m.opt.ls_iterations = self.ls_iterations;
        m.opt.tolerance = self.tolerance;
        for &g in foot_geoms {
            *m.geom_condim.add(g) = self.foot_condim;
        }
        // dofs 0..6 are the floating base; 6..nv the leg joints
        for d in 6..m.nv as usize {
            *m.dof_damping.add(d) = self.joint_damping;
            *m.dof_frictionloss.add(d) = self.joint_frictionloss;
            *m.dof_armature.add(d) = self.joint_armature;
        }
    }

    /// Reads the options of a compiled model (the inverse of applying them).
    ///
    /// # Safety
    /// As for applying: a valid model containing the foot geoms.
    pub(crate) unsafe fn read(m: &ffi::mjModel, foot_geoms: &[usize; 4]) -> Self {
        let cone = if m.opt.cone == ffi::mjtCone::mjCONE_ELLIPTIC as i32 {
            Cone::Elliptic
        } else {
            Cone::Pyramidal
        };
        let solver = match m.opt.solver {
            s if s == ffi::mjtSolver::mjSOL_PGS as i32 => Solver::Pgs,
            s if s == ffi::mjtSolver::mjSOL_CG as i32 => Solver::Cg,
            _ => Solver::Newton,
        };
        Self {
            cone,
            impratio: m.opt.impratio,
            foot_condim: *m.geom_condim.add(foot_geoms[0]),
            solver,
            iterations: m.opt.iterations,
            ls_iterations: m.opt.ls_iterations,
            tolerance: m.opt.tolerance,
            joint_damping: *m.dof_damping.add(6),
            joint_frictionloss: *m.dof_frictionloss.add(6),
            joint_armature: *m.dof_armature.add(6),
        }
    }
}
