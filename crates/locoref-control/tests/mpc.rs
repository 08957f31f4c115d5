//! Convex MPC: discretisation, condensation, constraints, statics and a clarabel cross-check.
#![allow(clippy::needless_range_loop)]

use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, SupportedConeT,
};
use locoref_control::mpc::{
    continuous_a, continuous_b, discretize, world_inertia_inv, ConvexMpc, InputMatrix, MpcConfig,
    MpcReference, MpcState, RpyCompensation, StateMatrix, StateVector, NU, NX,
};
use locoref_control::types::NLEGS;
use locoref_test_support::csc::dense_to_csc;
use nalgebra::{SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.026;
/// Go2 hip offsets (contact points under the hips), body frame.
const HIPS: [[f64; 2]; 4] = [
    [0.1934, -0.142],
    [0.1934, 0.142],
    [-0.1934, -0.142],
    [-0.1934, 0.142],
];
const COM_HEIGHT: f64 = 0.32 - 0.02404;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn u(rng: &mut ChaCha8Rng, a: f64) -> f64 {
    rng.random_range(-a..=a)
}

fn rand_vec(rng: &mut ChaCha8Rng, a: f64) -> Vector3<f64> {
    Vector3::new(u(rng, a), u(rng, a), u(rng, a))
}

/// A diagonal-trot schedule starting at phase `theta` (0.065 phase per 26 ms step).
fn trot(theta: f64, n: usize) -> Vec<[bool; NLEGS]> {
    let offsets = [0.0, 0.5, 0.5, 0.0];
    (0..n)
        .map(|k| {
            std::array::from_fn(|leg| {
                (theta + 0.065 * k as f64 - offsets[leg]).rem_euclid(1.0) < 0.5
            })
        })
        .collect()
}

/// Contact points under the hips of a body at `com` with yaw `yaw`, plus noise.
fn feet(
    rng: &mut ChaCha8Rng,
    com: &Vector3<f64>,
    yaw: f64,
    noise: f64,
    n: usize,
) -> Vec<[Vector3<f64>; NLEGS]> {
    let (s, c) = yaw.sin_cos();
    (0..n)
        .map(|_| {
            std::array::from_fn(|leg| {
                let [x, y] = HIPS[leg];
                Vector3::new(com.x + c * x - s * y, com.y + s * x + c * y, 0.0)
                    + rand_vec(rng, noise)
            })
        })
        .collect()
}

fn random_state(rng: &mut ChaCha8Rng, scale: f64) -> MpcState {
    MpcState {
        rpy: Vector3::new(u(rng, 0.2 * scale), u(rng, 0.2 * scale), u(rng, 3.0)),
        com_w: Vector3::new(u(rng, 2.0), u(rng, 2.0), COM_HEIGHT + u(rng, 0.05 * scale)),
        omega_w: rand_vec(rng, 1.0 * scale),
        vel_w: rand_vec(rng, 1.0 * scale),
    }
}

fn random_reference(rng: &mut ChaCha8Rng) -> MpcReference {
    MpcReference {
        vel_w: Vector3::new(u(rng, 1.0), u(rng, 0.3), 0.0),
        yaw_rate: u(rng, 0.3),
        com_height: COM_HEIGHT,
        ..Default::default()
    }
}

fn mpc() -> ConvexMpc {
    ConvexMpc::new(MpcConfig::default(), DT)
}

/// ẋ = A x + B u by RK4 with `steps` substeps over `dt` (u constant).
fn rk4(
    a: &StateMatrix,
    b: &InputMatrix,
    x: &StateVector,
    f: &SVector<f64, NU>,
    dt: f64,
    steps: usize,
) -> StateVector {
    let h = dt / steps as f64;
    let bu = b * f;
    let rhs = |x: &StateVector| a * x + bu;
    let mut x = *x;
    for _ in 0..steps {
        let k1 = rhs(&x);
        let k2 = rhs(&(x + k1 * (h / 2.0)));
        let k3 = rhs(&(x + k2 * (h / 2.0)));
        let k4 = rhs(&(x + k3 * h));
        x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    }
    x
}

#[test]
fn default_config_is_the_reference_and_serde_round_trips() {
    let c = MpcConfig::default();
    assert_eq!(c.horizon, 10);
    assert_eq!(c.iterations_between_mpc, 13);
    assert_eq!(
        c.weights,
        [0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1]
    );
    assert_eq!(c.alpha, 4e-5);
    assert_eq!(c.mu, 0.45);
    assert_eq!(c.mass, 15.206408);
    assert!(c.validate().is_ok());
    let s = toml::to_string(&c).unwrap();
    assert_eq!(toml::from_str::<MpcConfig>(&s).unwrap(), c);
    assert_eq!(
        toml::from_str::<MpcConfig>("horizon = 12").unwrap(),
        MpcConfig {
            horizon: 12,
            ..MpcConfig::default()
        }
    );
    assert!(toml::from_str::<MpcConfig>("horizn = 12").is_err());
    for bad in [
        MpcConfig {
            horizon: 0,
            ..MpcConfig::default()
        },
        MpcConfig {
            alpha: 0.0,
            ..MpcConfig::default()
        },
        MpcConfig {
            inertia_b: [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            ..MpcConfig::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?}");
    }
}

#[test]
fn fidelity_keys_are_omitted_at_their_defaults_and_round_trip_when_set() {
    // Omitted at the defaults, so configurations (and plan fingerprints) written before the keys
    // existed serialize unchanged.
    let s = toml::to_string(&MpcConfig::default()).unwrap();
    for key in [
        "gait_cycle",
        "solve_on_contact_switch",
        "integrate_position_reference",
        "rpy_compensation",
        "swing_clearance",
        "planner",
        "lateral_velocity_gain",
        "interleave_y",
    ] {
        assert!(!s.contains(key), "{key} in {s}");
    }
    let planner = locoref_control::planner::PlannerConfig {
        lateral_velocity_gain: 0.013,
        interleave_y: [0.016, -0.016, -0.004, 0.004],
        ..Default::default()
    };
    let c = MpcConfig {
        gait_cycle: Some(0.26),
        solve_on_contact_switch: true,
        integrate_position_reference: true,
        rpy_compensation: Some(RpyCompensation::default()),
        swing_clearance: Some(0.06),
        planner: Some(planner),
        ..MpcConfig::default()
    };
    assert!(c.validate().is_ok());
    let s = toml::to_string(&c).unwrap();
    assert_eq!(toml::from_str::<MpcConfig>(&s).unwrap(), c);
    for bad in [
        MpcConfig {
            gait_cycle: Some(0.0),
            ..c.clone()
        },
        MpcConfig {
            swing_clearance: Some(f64::NAN),
            ..c.clone()
        },
        MpcConfig {
            rpy_compensation: Some(RpyCompensation {
                integral_limit: -1.0,
                ..RpyCompensation::default()
            }),
            ..c.clone()
        },
    ] {
        let e = bad.validate().unwrap_err();
        assert!(
            e.contains("gait_cycle")
                || e.contains("swing_clearance")
                || e.contains("integral_limit"),
            "{e}"
        );
    }
}

#[test]
fn an_integrated_start_and_roll_pitch_references_shape_the_reference_trajectory() {
    // Cheetah-Software's trajAll: step k (the state after k + 1 steps) at p_start + k dt v, the
    // roll and pitch references constant over the horizon.
    let mut r = rng(21);
    let mut m = mpc();
    let x0 = random_state(&mut r, 0.1);
    let start = x0.com_w.xy() + nalgebra::Vector2::new(0.07, -0.04);
    let reference = MpcReference {
        vel_w: Vector3::new(0.8, 0.1, 0.0),
        yaw_rate: 0.0,
        com_height: COM_HEIGHT,
        start_xy_w: Some(start),
        roll: 0.02,
        pitch: -0.03,
    };
    let n = m.horizon();
    let contacts = trot(0.1, n);
    let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.0, n);
    m.build(&x0, &reference, &contacts, &feet_w);
    for k in 0..n {
        let xr = &m.x_ref()[13 * k..13 * (k + 1)];
        let p = start + reference.vel_w.xy() * (k as f64 * DT);
        assert!(
            (xr[3] - p.x).abs() < 1e-12 && (xr[4] - p.y).abs() < 1e-12,
            "step {k}"
        );
        assert_eq!((xr[0], xr[1]), (0.02, -0.03), "step {k}");
    }
    // The default (no start) is the measured CoM advanced by (k + 1) dt v.
    let measured = MpcReference {
        start_xy_w: None,
        roll: 0.0,
        pitch: 0.0,
        ..reference
    };
    m.build(&x0, &measured, &contacts, &feet_w);
    for k in 0..n {
        let xr = &m.x_ref()[13 * k..13 * (k + 1)];
        let p = reference_position(&x0, &measured, k + 1, false);
        assert!(
            (xr[3] - p.x).abs() < 1e-12 && (xr[4] - p.y).abs() < 1e-12,
            "step {k}"
        );
        assert_eq!((xr[0], xr[1]), (0.0, 0.0));
    }
}

#[test]
fn discretization_matches_rk4_of_the_continuous_model() {
    let cfg = MpcConfig::default();
    let ib_inv = cfg.inertia_b().try_inverse().unwrap();
    let mut r = rng(1);
    for _ in 0..20 {
        let yaw = u(&mut r, 3.1);
        let a = continuous_a(yaw);
        let levers: [Vector3<f64>; NLEGS] = std::array::from_fn(|_| rand_vec(&mut r, 0.3));
        let b = continuous_b(&world_inertia_inv(&ib_inv, yaw), cfg.mass, &levers);
        let x = random_state(&mut r, 1.0).to_vector(cfg.gravity);
        let f = SVector::<f64, NU>::from_fn(|_, _| r.random_range(-50.0..150.0));
        let (ad, phi) = discretize(&a, DT);
        let x_d = ad * x + phi * b * f;
        let x_rk = rk4(&a, &b, &x, &f, DT, 200);
        let err = (x_d - x_rk).amax();
        assert!(err < 1e-11 * (1.0 + x_rk.amax()), "{err:e}\n{x_d}\n{x_rk}");
        // Exact closed form of the nilpotent model: A_d = I + A dt + A² dt²/2.
        let closed = StateMatrix::identity() + a * DT + a * a * (DT * DT / 2.0);
        assert!((ad - closed).amax() < 1e-15);
        // The ω̇ rows: dt I_w⁻¹ Σ r × f; v̇ rows: dt (Σ f / m − g).
        let mut tau = Vector3::zeros();
        let mut fsum = Vector3::zeros();
        for leg in 0..NLEGS {
            let fl = Vector3::new(f[3 * leg], f[3 * leg + 1], f[3 * leg + 2]);
            tau += levers[leg].cross(&fl);
            fsum += fl;
        }
        let dw = world_inertia_inv(&ib_inv, yaw) * tau * DT;
        let dv = (fsum / cfg.mass - Vector3::new(0.0, 0.0, cfg.gravity)) * DT;
        for i in 0..3 {
            assert!((x_d[6 + i] - x[6 + i] - dw[i]).abs() < 1e-10);
            assert!((x_d[9 + i] - x[9 + i] - dv[i]).abs() < 1e-10);
        }
    }
}

#[test]
fn discretize_is_a_matrix_exponential_for_general_matrices_too() {
    // A non-nilpotent, large-norm matrix exercises the series and the squarings.
    let mut r = rng(2);
    for scale in [0.1, 5.0, 60.0] {
        let a = StateMatrix::from_fn(|_, _| u(&mut r, scale));
        let b = InputMatrix::from_fn(|_, _| u(&mut r, 1.0));
        let x = StateVector::from_fn(|_, _| u(&mut r, 1.0));
        let f = SVector::<f64, NU>::from_fn(|_, _| u(&mut r, 1.0));
        let dt = 0.02;
        let (ad, phi) = discretize(&a, dt);
        let x_d = ad * x + phi * b * f;
        let x_rk = rk4(&a, &b, &x, &f, dt, 20_000);
        let err = (x_d - x_rk).amax() / (1.0 + x_rk.amax());
        assert!(err < 1e-9, "scale {scale}: {err:e}");
    }
}

#[test]
fn condensed_prediction_reproduces_step_by_step_simulation() {
    let mut r = rng(3);
    let mut m = mpc();
    let n = m.horizon();
    for case in 0..12 {
        let x0 = random_state(&mut r, 1.0);
        let reference = random_reference(&mut r);
        // Random schedules (some steps in flight) and trot schedules.
        let contacts: Vec<[bool; NLEGS]> = if case % 2 == 0 {
            (0..n)
                .map(|_| std::array::from_fn(|_| r.random_bool(0.6)))
                .collect()
        } else {
            trot(u(&mut r, 1.0).abs(), n)
        };
        let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.05, n);
        m.build(&x0, &reference, &contacts, &feet_w);
        let nv = m.n_vars();
        let expect_blocks: usize = contacts.iter().flatten().filter(|&&c| c).count();
        assert_eq!(nv, 3 * expect_blocks);
        let forces: Vec<f64> = (0..nv).map(|_| r.random_range(-60.0..160.0)).collect();

        // Step-by-step simulation with the swing legs' forces zero.
        let mut x = x0.to_vector(9.81);
        assert_eq!(&x, m.x0());
        let rows = NX * n;
        for k in 0..n {
            let mut f = SVector::<f64, NU>::zeros();
            for b in 0..nv / 3 {
                let (step, leg) = m.var_block(b);
                assert!(contacts[step][leg]);
                if step == k {
                    for j in 0..3 {
                        f[3 * leg + j] = forces[3 * b + j];
                    }
                }
            }
            x = m.a_d() * x + m.b_d(k) * f;
            // Condensed: A_qp x₀ + B_qp U, rows of step k.
            for i in 0..NX {
                let row = NX * k + i;
                let mut pred: f64 = (0..NX).map(|j| m.aqp()[row * NX + j] * m.x0()[j]).sum();
                for c in 0..nv {
                    pred += m.bqp(row, c) * forces[c];
                }
                let tol = 1e-10 * (1.0 + x[i].abs());
                assert!(
                    (pred - x[i]).abs() < tol,
                    "case {case} step {k} state {i}: {pred} vs {}",
                    x[i]
                );
            }
        }
        // A_qp block k is A_d^(k+1).
        let mut p = StateMatrix::identity();
        for k in 0..n {
            p = m.a_d() * p;
            for i in 0..NX {
                for j in 0..NX {
                    assert!((m.aqp()[(NX * k + i) * NX + j] - p[(i, j)]).abs() < 1e-12);
                }
            }
        }
        // B_qp is block lower triangular: zero before a column's step, B_{d,k} at it, then
        // propagated by A_d.
        for c in 0..nv {
            let (step, leg) = m.var_block(c / 3);
            for row in 0..rows {
                let k = row / NX;
                let i = row % NX;
                let expect = if k < step {
                    0.0
                } else if k == step {
                    m.b_d(step)[(i, 3 * leg + c % 3)]
                } else {
                    (0..NX)
                        .map(|j| m.a_d()[(i, j)] * m.bqp(NX * (k - 1) + j, c))
                        .sum()
                };
                assert!(
                    (m.bqp(row, c) - expect).abs() < 1e-14,
                    "column {c} row {row}"
                );
            }
        }
    }
}

/// The reference CoM position at time k·dt: the commanded velocity turned by ψ̇ t (midpoint rule)
/// or held constant.
fn reference_position(
    x0: &MpcState,
    reference: &MpcReference,
    k: usize,
    turn: bool,
) -> Vector3<f64> {
    let mut p = x0.com_w.xy();
    for j in 0..k {
        let a = if turn {
            reference.yaw_rate * (j as f64 + 0.5) * DT
        } else {
            0.0
        };
        let (s, c) = a.sin_cos();
        let v = reference.vel_w;
        p += nalgebra::Vector2::new(c * v.x - s * v.y, s * v.x + c * v.y) * DT;
    }
    Vector3::new(p.x, p.y, reference.com_height)
}

#[test]
fn input_matrices_use_lever_arms_about_the_reference_com() {
    let ib_inv = MpcConfig::default().inertia_b().try_inverse().unwrap();
    let mut r = rng(4);
    for turn in [true, false] {
        let cfg = MpcConfig {
            turn_reference: turn,
            ..MpcConfig::default()
        };
        let mut m = ConvexMpc::new(cfg.clone(), DT);
        let n = m.horizon();
        let x0 = random_state(&mut r, 1.0);
        let reference = random_reference(&mut r);
        let contacts = vec![[true; NLEGS]; n];
        let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.05, n);
        m.build(&x0, &reference, &contacts, &feet_w);
        let yaw = x0.rpy.z;
        let (_, phi) = discretize(&continuous_a(yaw), DT);
        for k in 0..n {
            let com = if k == 0 {
                x0.com_w
            } else {
                reference_position(&x0, &reference, k, turn)
            };
            let levers: [Vector3<f64>; NLEGS] = std::array::from_fn(|leg| feet_w[k][leg] - com);
            let b = phi * continuous_b(&world_inertia_inv(&ib_inv, yaw), cfg.mass, &levers);
            assert!((b - m.b_d(k)).amax() < 1e-12, "turn {turn} step {k}");
        }
        // Reference: yaw and position integrate the command; ω_z and v are the command.
        for k in 0..n {
            let xr = &m.x_ref()[NX * k..NX * (k + 1)];
            let t = (k + 1) as f64 * DT;
            let p = reference_position(&x0, &reference, k + 1, turn);
            let a = if turn { reference.yaw_rate * t } else { 0.0 };
            let (s, c) = a.sin_cos();
            let v = reference.vel_w;
            assert!((xr[2] - (yaw + reference.yaw_rate * t)).abs() < 1e-12);
            assert!((xr[3] - p.x).abs() < 1e-12 && (xr[4] - p.y).abs() < 1e-12);
            assert_eq!(xr[5], COM_HEIGHT);
            assert_eq!(xr[8], reference.yaw_rate);
            assert!((xr[9] - (c * v.x - s * v.y)).abs() < 1e-12);
            assert!((xr[10] - (s * v.x + c * v.y)).abs() < 1e-12);
            assert_eq!(xr[12], 9.81);
            assert_eq!([xr[0], xr[1], xr[6], xr[7], xr[11]], [0.0; 5]);
        }
    }
}

#[test]
fn condensed_cost_matches_the_simulated_cost() {
    // ½UᵀHU + gᵀU differs from Σ (x − x_ref)ᵀQ(x − x_ref) + α‖U‖² by a constant.
    let mut r = rng(5);
    let mut m = mpc();
    let n = m.horizon();
    for case in 0..6 {
        let x0 = random_state(&mut r, 1.0);
        let reference = random_reference(&mut r);
        let contacts = trot(0.1 * case as f64, n);
        let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.03, n);
        m.build(&x0, &reference, &contacts, &feet_w);
        let nv = m.n_vars();
        let (h, g) = (m.qp_hessian().to_vec(), m.qp_gradient().to_vec());
        let quad = |x: &[f64]| -> f64 {
            let mut s = 0.0;
            for i in 0..nv {
                let hx: f64 = (0..nv).map(|j| h[i * nv + j] * x[j]).sum();
                s += x[i] * (0.5 * hx + g[i]);
            }
            s
        };
        let zero = vec![0.0; nv];
        let c0 = m.cost(&zero);
        for _ in 0..5 {
            let x: Vec<f64> = (0..nv).map(|_| r.random_range(-50.0..150.0)).collect();
            let lhs = m.cost(&x) - c0;
            let rhs = quad(&x);
            assert!(
                (lhs - rhs).abs() < 1e-9 * (1.0 + lhs.abs()),
                "{lhs} vs {rhs}"
            );
        }
        // H symmetric.
        for i in 0..nv {
            for j in 0..nv {
                assert_eq!(h[i * nv + j], h[j * nv + i]);
            }
        }
    }
}

/// Checks every pyramid and bound row of a solution and the step-0 forces of swing legs.
fn check_solution(m: &ConvexMpc, contacts: &[[bool; NLEGS]], label: &str) {
    let cfg = m.config();
    let u = m.solution();
    let tol = 1e-7 * (1.0 + u.iter().fold(0.0f64, |a, v| a.max(v.abs())));
    for b in 0..m.n_vars() / 3 {
        let (step, leg) = m.var_block(b);
        assert!(contacts[step][leg], "{label}: variable for a swing leg");
        let (fx, fy, fz) = (u[3 * b], u[3 * b + 1], u[3 * b + 2]);
        assert!(fz >= -tol, "{label}: fz {fz}");
        assert!(fz <= cfg.f_max + tol, "{label}: fz {fz}");
        assert!(fx.abs() <= cfg.mu * fz + tol, "{label}: fx {fx} fz {fz}");
        assert!(fy.abs() <= cfg.mu * fz + tol, "{label}: fy {fy} fz {fz}");
    }
    // Every QP row too (C U ≥ d).
    let (c, d) = m.qp_constraints();
    let nv = m.n_vars();
    for (i, di) in d.iter().enumerate() {
        let row: f64 = (0..nv).map(|j| c[i * nv + j] * u[j]).sum();
        assert!(row >= di - tol, "{label}: row {i}: {row} < {di}");
    }
    for leg in 0..NLEGS {
        if !contacts[0][leg] {
            assert_eq!(
                m.forces_w()[leg],
                Vector3::zeros(),
                "{label}: swing leg {leg}"
            );
        } else {
            let b = (0..nv / 3).find(|&b| m.var_block(b) == (0, leg)).unwrap();
            assert_eq!(
                m.forces_w()[leg],
                Vector3::new(u[3 * b], u[3 * b + 1], u[3 * b + 2])
            );
        }
    }
}

#[test]
fn solutions_satisfy_friction_and_bounds_and_swing_legs_get_zero() {
    let mut r = rng(6);
    let mut m = mpc();
    let n = m.horizon();
    let mut active_total = 0;
    for case in 0..30 {
        // Strongly perturbed states so that friction faces and the f_max bound are active.
        let x0 = random_state(&mut r, 3.0);
        let reference = random_reference(&mut r);
        let contacts = if case % 3 == 0 {
            (0..n)
                .map(|_| std::array::from_fn(|_| r.random_bool(0.5)))
                .collect()
        } else {
            trot(u(&mut r, 1.0).abs(), n)
        };
        let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.05, n);
        m.solve(&x0, &reference, &contacts, &feet_w);
        let s = *m.stats();
        assert!(s.ok, "case {case}: {s:?}");
        active_total += s.n_active;
        check_solution(&m, &contacts, &format!("case {case}"));
    }
    assert!(
        active_total > 30,
        "constraints rarely active ({active_total})"
    );
}

#[test]
fn standing_at_the_reference_supports_the_weight_without_torque() {
    let cfg = MpcConfig::default();
    let mg = cfg.mass * cfg.gravity;
    let mut m = mpc();
    let n = m.horizon();
    let mut r = rng(7);
    for yaw in [0.0, 0.7, -2.5] {
        // CoM above the centroid of the feet, shifted by the CoM offset as on the robot.
        let com = Vector3::new(0.3, -0.2, COM_HEIGHT);
        let x0 = MpcState {
            rpy: Vector3::new(0.0, 0.0, yaw),
            com_w: com,
            omega_w: Vector3::zeros(),
            vel_w: Vector3::zeros(),
        };
        let reference = MpcReference {
            vel_w: Vector3::zeros(),
            yaw_rate: 0.0,
            com_height: COM_HEIGHT,
            ..Default::default()
        };
        let contacts = vec![[true; NLEGS]; n];
        let mut feet_w = feet(&mut r, &com, yaw, 0.0, n);
        // Uneven stance: shift one foot, the forces must redistribute.
        for k in 0..n {
            feet_w[k][0].x += 0.03;
        }
        let f = *m.solve(&x0, &reference, &contacts, &feet_w);
        assert!(m.stats().ok);
        check_solution(&m, &contacts, "standing");
        let sum: Vector3<f64> = f.iter().sum();
        let tau: Vector3<f64> = (0..NLEGS).map(|l| (feet_w[0][l] - com).cross(&f[l])).sum();
        assert!(
            (sum.z - mg).abs() < 0.01 * mg,
            "yaw {yaw}: Σfz {} vs mg {mg}",
            sum.z
        );
        assert!(sum.xy().norm() < 0.02 * mg, "yaw {yaw}: Σf {sum:?}");
        assert!(tau.norm() < 0.3, "yaw {yaw}: torque {tau}");
        // The first predicted step stays at rest (the end of the horizon drifts a little in
        // pitch: its forces barely affect the predicted states and the pitch weight is small).
        let x_1 = m.predicted_state(1);
        assert!(
            x_1.fixed_rows::<3>(6).norm() < 0.05,
            "yaw {yaw}: ω_1 {:?}",
            x_1.as_slice()
        );
        assert!(
            x_1.fixed_rows::<3>(9).norm() < 0.01,
            "yaw {yaw}: v_1 {:?}",
            x_1.as_slice()
        );
        let x_n = m.predicted_state(n);
        assert!((x_n[5] - COM_HEIGHT).abs() < 2e-3, "height {}", x_n[5]);
    }
}

/// clarabel's minimiser of ½UᵀHU + gᵀU s.t. CU ≥ d.
fn clarabel(m: &ConvexMpc) -> Vec<f64> {
    let nv = m.n_vars();
    let (c, d) = m.qp_constraints();
    let nc = d.len();
    let p = dense_to_csc(nv, nv, m.qp_hessian(), true);
    let neg_c: Vec<f64> = c.iter().map(|v| -v).collect();
    let a = dense_to_csc(nc, nv, &neg_c, false);
    let b: Vec<f64> = d.iter().map(|v| -v).collect();
    let cones: Vec<SupportedConeT<f64>> = vec![NonnegativeConeT(nc)];
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        tol_ktratio: 1e-10,
        max_iter: 500,
        ..DefaultSettings::default()
    };
    let mut s = DefaultSolver::new(&p, m.qp_gradient(), &a, &b, &cones, settings).unwrap();
    s.solve();
    assert!(
        matches!(
            s.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ),
        "clarabel: {:?}",
        s.solution.status
    );
    s.solution.x.clone()
}

#[test]
fn qp_solution_matches_clarabel() {
    let mut r = rng(8);
    let mut m = mpc();
    let n = m.horizon();
    let cases: Vec<(&str, f64)> = vec![
        ("trot nominal", 0.3),
        ("trot perturbed", 1.5),
        ("trot strongly perturbed", 3.0),
        ("standing perturbed", 2.0),
        ("random schedule", 2.0),
        ("trot at the transition", 1.0),
    ];
    for (i, (label, scale)) in cases.into_iter().enumerate() {
        let x0 = random_state(&mut r, scale);
        let reference = random_reference(&mut r);
        let contacts = match i {
            3 => vec![[true; NLEGS]; n],
            4 => (0..n)
                .map(|_| std::array::from_fn(|_| r.random_bool(0.6)))
                .collect(),
            5 => trot(0.49, n),
            _ => trot(u(&mut r, 1.0).abs(), n),
        };
        let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.04, n);
        m.solve(&x0, &reference, &contacts, &feet_w);
        assert!(m.stats().ok, "{label}");
        let ours = m.solution().to_vec();
        let theirs = clarabel(&m);
        let scale_f = ours.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let dx = ours
            .iter()
            .zip(&theirs)
            .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
        assert!(
            dx < 1e-5 * scale_f,
            "{label}: |Δu|∞ = {dx:e} (scale {scale_f})"
        );
        let (c_ours, c_theirs) = (m.cost(&ours), m.cost(&theirs));
        assert!(
            c_ours <= c_theirs + 1e-8 * (1.0 + c_theirs.abs()),
            "{label}: cost {c_ours} vs clarabel {c_theirs}"
        );
        eprintln!(
            "{label}: n = {}, active = {}, iterations = {}, |Δu|∞ = {dx:.2e}",
            m.n_vars(),
            m.stats().n_active,
            m.stats().iterations
        );
    }
}

#[test]
fn flight_steps_have_no_variables_and_all_flight_gives_zero_forces() {
    let mut r = rng(9);
    let mut m = mpc();
    let n = m.horizon();
    let x0 = random_state(&mut r, 1.0);
    let reference = random_reference(&mut r);
    let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.0, n);
    let contacts = vec![[false; NLEGS]; n];
    let f = *m.solve(&x0, &reference, &contacts, &feet_w);
    assert_eq!(m.n_vars(), 0);
    assert!(m.stats().ok);
    assert_eq!(f, [Vector3::zeros(); NLEGS]);
    // Only step 3 in stance: the forces of step 0 are zero, 12 variables.
    let mut contacts = vec![[false; NLEGS]; n];
    contacts[3] = [true; NLEGS];
    let f = *m.solve(&x0, &reference, &contacts, &feet_w);
    assert_eq!(m.n_vars(), 12);
    assert_eq!(f, [Vector3::zeros(); NLEGS]);
    check_solution(&m, &contacts, "late stance");
}

#[test]
#[ignore = "timing; run with --release -- --ignored --nocapture"]
fn solve_time_of_trot_and_standing_problems() {
    let mut r = rng(10);
    let mut m = mpc();
    let n = m.horizon();
    for (label, standing) in [("trot", false), ("standing", true)] {
        let mut total = Vec::new();
        let mut qp = Vec::new();
        for i in 0..400 {
            let x0 = random_state(&mut r, 0.5);
            let reference = random_reference(&mut r);
            let contacts = if standing {
                vec![[true; NLEGS]; n]
            } else {
                trot(0.0025 * i as f64, n)
            };
            let feet_w = feet(&mut r, &x0.com_w, x0.rpy.z, 0.03, n);
            m.solve(&x0, &reference, &contacts, &feet_w);
            total.push(m.stats().solve_time_us);
            qp.push(m.stats().qp_time_us);
        }
        total.sort_by(f64::total_cmp);
        qp.sort_by(f64::total_cmp);
        eprintln!(
            "{label}: n = {}, total median {:.1} µs max {:.1}; QP median {:.1} max {:.1}",
            m.n_vars(),
            total[200],
            total[399],
            qp[200],
            qp[399]
        );
    }
}
