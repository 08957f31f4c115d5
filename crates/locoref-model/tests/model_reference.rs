//! Our Go2 MJCF against the numbers of MuJoCo Menagerie's go2.xml (the reference model).
#![allow(clippy::approx_constant)] // the reference model's literal range values

use locoref_model::constants::{MJ_LEGS, TORQUE_LIMITS};
use locoref_model::{Go2Model, Go2Sim};
use mujoco_rs::mujoco_c as ffi;
use nalgebra::{UnitQuaternion, Vector3};
use std::ffi::CString;

fn id(m: &ffi::mjModel, kind: ffi::mjtObj, name: &str) -> usize {
    let c = CString::new(name).unwrap();
    let i = unsafe { ffi::mj_name2id(m, kind as i32, c.as_ptr()) };
    assert!(i >= 0, "{name} missing");
    i as usize
}

#[test]
fn total_and_per_body_masses_match_reference() {
    let model = Go2Model::load_default().unwrap();
    let total = model.total_mass();
    assert!((total - 15.21).abs() / 15.21 < 0.01, "total mass {total}");
    assert!((total - 15.206408).abs() < 1e-6, "total mass {total}");
    let m = model.mj.ffi();
    let mass = |name: &str| unsafe { *m.body_mass.add(id(m, ffi::mjtObj::mjOBJ_BODY, name)) };
    assert_eq!(mass("base"), 6.921);
    for leg in MJ_LEGS {
        assert_eq!(mass(&format!("{leg}_hip")), 0.678);
        assert_eq!(mass(&format!("{leg}_thigh")), 1.152);
        assert_eq!(mass(&format!("{leg}_calf")), 0.241352);
    }
    // Base inertia (principal moments) as in the reference.
    let b = id(m, ffi::mjtObj::mjOBJ_BODY, "base");
    let inertia = unsafe { std::slice::from_raw_parts(m.body_inertia.add(3 * b), 3) };
    let mut got = inertia.to_vec();
    got.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let mut want = [0.107027, 0.0980771, 0.0244531];
    want.sort_by(|a, b| a.partial_cmp(b).unwrap());
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-9, "{got:?}");
    }
}

#[test]
fn joint_ranges_axes_and_passive_parameters_match_reference() {
    let model = Go2Model::load_default().unwrap();
    let m = model.mj.ffi();
    for leg in MJ_LEGS {
        let front = leg.starts_with('F');
        let expect: [(&str, [f64; 2], [f64; 3]); 3] = [
            ("hip", [-1.0472, 1.0472], [1.0, 0.0, 0.0]),
            (
                "thigh",
                if front {
                    [-1.5708, 3.4907]
                } else {
                    [-0.5236, 4.5379]
                },
                [0.0, 1.0, 0.0],
            ),
            ("calf", [-2.7227, -0.83776], [0.0, 1.0, 0.0]),
        ];
        for (kind, range, axis) in expect {
            let j = id(m, ffi::mjtObj::mjOBJ_JOINT, &format!("{leg}_{kind}_joint"));
            let r = unsafe { std::slice::from_raw_parts(m.jnt_range.add(2 * j), 2) };
            let a = unsafe { std::slice::from_raw_parts(m.jnt_axis.add(3 * j), 3) };
            assert_eq!(r, range, "{leg}_{kind} range");
            assert_eq!(a, axis, "{leg}_{kind} axis");
            assert_eq!(unsafe { *m.jnt_limited.add(j) } as i32, 1);
            let dof = unsafe { *m.jnt_dofadr.add(j) } as usize;
            unsafe {
                assert_eq!(*m.dof_damping.add(dof), 2.0);
                assert_eq!(*m.dof_armature.add(dof), 0.01);
                assert_eq!(*m.dof_frictionloss.add(dof), 0.2);
            }
        }
    }
}

#[test]
fn options_actuators_and_contacts_match_the_paper_and_reference() {
    let model = Go2Model::load_default().unwrap();
    let m = model.mj.ffi();
    assert_eq!(m.opt.timestep, 0.002);
    assert_eq!(m.opt.impratio, 100.0);
    assert_eq!(m.opt.cone, ffi::mjtCone::mjCONE_ELLIPTIC as i32);
    // Motors: abduction/hip ±23.7, knee ±45.43 N·m, in Menagerie order.
    for a in 0..12 {
        let r = unsafe { std::slice::from_raw_parts(m.actuator_ctrlrange.add(2 * a), 2) };
        let lim = TORQUE_LIMITS[a % 3];
        assert_eq!(r, [-lim, lim], "actuator {a}");
        assert_eq!(unsafe { *m.actuator_ctrllimited.add(a) } as i32, 1);
    }
    let floor = model.ids.floor_geom;
    assert_eq!(unsafe { *m.geom_friction.add(3 * floor) }, 1.0);
    for leg in 0..4 {
        let g = model.ids.foot_geom[leg];
        unsafe {
            assert_eq!(*m.geom_size.add(3 * g), 0.022);
            assert_eq!(*m.geom_condim.add(g), 6);
            assert_eq!(*m.geom_priority.add(g), 1);
            assert_eq!(
                *m.geom_friction.add(3 * g),
                1.0,
                "foot friction = ground friction"
            );
            let solimp = std::slice::from_raw_parts(m.geom_solimp.add(5 * g), 3);
            assert_eq!(solimp, [0.015, 1.0, 0.022]);
            assert_eq!(*m.geom_margin.add(g), 0.001);
        }
    }
    // Primitive geoms only: no meshes.
    assert_eq!(m.nmesh, 0);
}

#[test]
fn base_collision_geometry_can_touch_the_floor() {
    let model = Go2Model::load_default().unwrap();
    let mut sim = Go2Sim::new(&model);
    // Upside down, dropped from 0.2 m: the base must land on the floor.
    let quat = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let (hip, knee) = (0.9, -1.8);
    let q = [
        0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee,
    ];
    sim.reset(&Vector3::new(0.0, 0.0, 0.2), &quat, &q);
    let mut max_force: f64 = 0.0;
    for _ in 0..500 {
        sim.step();
        max_force = max_force.max(sim.base_contact_force());
    }
    assert!(max_force > 1.0, "base contact force {max_force}");
    // Standing on its feet, the base does not touch.
    let mut sim = Go2Sim::new(&model);
    stand(&mut sim, 0.325);
    for _ in 0..50 {
        sim.step();
        assert_eq!(sim.base_contact_force(), 0.0);
    }
}

#[test]
fn paper_order_state_maps_to_menagerie_joints() {
    let model = Go2Model::load_default().unwrap();
    let mut sim = Go2Sim::new(&model);
    let q: [f64; 12] = std::array::from_fn(|j| 0.01 * j as f64 - 0.05);
    let mut q_ok = q;
    for leg in 0..4 {
        q_ok[3 * leg + 2] = -1.5; // inside the knee range
    }
    sim.reset(
        &Vector3::new(0.0, 0.0, 0.5),
        &UnitQuaternion::identity(),
        &q_ok,
    );
    let d = sim.mj_data();
    let qpos = unsafe { std::slice::from_raw_parts(d.qpos, 19) };
    // Paper joint 0 (FR abduction) is Menagerie joint 3 (FR_hip_joint, qpos 7 + 3).
    assert_eq!(qpos[7 + 3], q_ok[0]);
    // Paper joint 3 (FL abduction) is Menagerie joint 0.
    assert_eq!(qpos[7], q_ok[3]);
    // Paper HR (leg 2) is Menagerie RR (leg 3); paper HL (leg 3) is RL (leg 2).
    assert_eq!(qpos[7 + 9 + 1], q_ok[7]);
    assert_eq!(qpos[7 + 6 + 1], q_ok[10]);
    assert_eq!(sim.state().q, q_ok);
    // The paper's FR foot is on the right (y < 0) and in front (x > 0).
    stand(&mut sim, 0.32);
    let mut ev = locoref_model::DynamicsEvaluator::new(&model);
    let mut snap = locoref_control::DynamicsSnapshot::default();
    ev.evaluate(&sim.state(), &mut snap);
    assert!(snap.foot_pos_w[0].x > 0.0 && snap.foot_pos_w[0].y < 0.0);
    assert!(snap.foot_pos_w[1].x > 0.0 && snap.foot_pos_w[1].y > 0.0);
    assert!(snap.foot_pos_w[2].x < 0.0 && snap.foot_pos_w[2].y < 0.0);
    assert!(snap.foot_pos_w[3].x < 0.0 && snap.foot_pos_w[3].y > 0.0);
}

#[test]
fn physics_defaults_are_the_compiled_model_and_apply_per_sim() {
    use locoref_model::physics::{Cone, Solver};
    use locoref_model::PhysicsConfig;
    let model = Go2Model::load_default().unwrap();
    assert_eq!(model.physics(), PhysicsConfig::default());
    let fast = PhysicsConfig {
        cone: Cone::Pyramidal,
        impratio: 1.0,
        foot_condim: 3,
        solver: Solver::Cg,
        iterations: 20,
        ls_iterations: 10,
        tolerance: 1e-6,
        joint_damping: 0.0,
        joint_frictionloss: 0.0,
        joint_armature: 0.02,
    };
    let mut sim = Go2Sim::with_physics(&model, &fast);
    assert_eq!(sim.physics(), fast);
    // The shared model keeps its values.
    assert_eq!(model.physics(), PhysicsConfig::default());
    // Standing on four feet, a foot-floor contact has the configured dimension.
    stand(&mut sim, 0.32);
    for _ in 0..20 {
        sim.step();
    }
    let d = sim.mj_data();
    assert!(d.ncon >= 4, "{} contacts", d.ncon);
    for i in 0..d.ncon as usize {
        // SAFETY: ncon valid contacts.
        assert_eq!(unsafe { (*d.contact.add(i)).dim }, 3);
    }
    assert!(PhysicsConfig {
        foot_condim: 2,
        ..PhysicsConfig::default()
    }
    .validate()
    .unwrap_err()
    .contains("foot_condim"));
    assert!(PhysicsConfig {
        joint_damping: -1.0,
        ..PhysicsConfig::default()
    }
    .validate()
    .unwrap_err()
    .contains("joint_damping"));
}

#[test]
fn sims_share_the_model_until_a_parameter_differs() {
    let model = Go2Model::load_default().unwrap();
    let mut sim = Go2Sim::new(&model);
    stand(&mut sim, 0.33);
    for _ in 0..30 {
        sim.step();
    }
    // Nominal values and default physics keep the shared model.
    sim.set_ground_friction(None);
    sim.set_physics(&locoref_model::PhysicsConfig::default());
    assert!(sim.shares_model());
    let mut twin = sim.clone();
    // Randomized friction: copy on write, the state carried over, the shared model untouched.
    let before = sim.state();
    sim.set_ground_friction(Some(0.7));
    assert!(!sim.shares_model());
    assert_eq!(sim.state(), before);
    assert_eq!(sim.ground_friction(), 0.7);
    assert_eq!(twin.ground_friction(), 1.0);
    assert!(twin.shares_model());
    // Same friction back: the copy steps exactly like the shared model.
    sim.set_ground_friction(None);
    for _ in 0..50 {
        sim.step();
        twin.step();
    }
    assert_eq!(sim.state(), twin.state());
}

/// Resets `sim` to the nominal standing pose (0.32 m leg angles), level, base at height `z`.
fn stand(sim: &mut Go2Sim, z: f64) {
    let (hip, knee) = locoref_model::constants::nominal_leg_angles(0.32);
    let q = [
        0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee, 0.0, hip, knee,
    ];
    sim.reset(&Vector3::new(0.0, 0.0, z), &UnitQuaternion::identity(), &q);
}

#[test]
fn sensors_read_the_imu_and_encoders_and_change_no_physics() {
    let model = Go2Model::load_default().unwrap();
    assert!(model.has_sensors());
    let mut sim = Go2Sim::new(&model);
    let mut plain = Go2Sim::new(&model);
    let mut r = locoref_control::SensorReadings::default();
    assert!(!sim.sensors_enabled() && !sim.read_sensors(&mut r));
    sim.enable_sensors().unwrap();
    assert!(sim.sensors_enabled() && !sim.shares_model() && plain.shares_model());
    // A tilted, spinning robot dropped from 0.45 m with its joints moving.
    let quat = UnitQuaternion::from_euler_angles(0.1, -0.05, 0.3);
    for s in [&mut sim, &mut plain] {
        stand(s, 0.45);
        let q = s.state().q;
        s.reset(&Vector3::new(0.2, -0.1, 0.45), &quat, &q);
        let d = s.mj_data_mut();
        let qvel = unsafe { std::slice::from_raw_parts_mut(d.qvel, 18) };
        qvel[..6].copy_from_slice(&[0.3, 0.1, -0.2, 0.4, -0.3, 0.6]);
        for (i, v) in qvel[6..].iter_mut().enumerate() {
            *v = 0.1 * i as f64 - 0.5;
        }
    }
    let tau: [f64; 12] = std::array::from_fn(|j| 2.0 * (j as f64 - 5.5));
    for k in 0..50 {
        let before = sim.state();
        sim.set_torques(&tau);
        plain.set_torques(&tau);
        sim.step();
        plain.step();
        // the physics with sensors is bit-identical to the physics without
        assert_eq!(sim.state(), plain.state(), "step {k}");
        // the readings are those of the state the step started from
        assert!(sim.read_sensors(&mut r));
        assert!(r.imu_quat_wb.angle_to(&before.quat_wb) < 1e-12, "step {k}");
        assert!((r.gyro_b - before.omega_b).norm() < 1e-12, "step {k}");
        assert_eq!(r.q, before.q);
        assert_eq!(r.qd, before.qd);
    }
    // Standing still on the floor it reads +g along the body's z axis.
    stand(&mut sim, 0.32);
    let q0 = sim.state().q;
    for _ in 0..1000 {
        let s = sim.state();
        let pd: [f64; 12] = std::array::from_fn(|j| 60.0 * (q0[j] - s.q[j]) - 2.0 * s.qd[j]);
        sim.set_torques(&pd);
        sim.step();
    }
    let s = sim.state();
    assert!(s.vel_w.norm() < 0.05, "{:?}", s.vel_w);
    sim.read_sensors(&mut r);
    let g_b = s.quat_wb.inverse() * Vector3::new(0.0, 0.0, 9.81);
    assert!(
        (r.accel_b - g_b).norm() < 0.3,
        "{:?} vs {:?}",
        r.accel_b,
        g_b
    );
}
