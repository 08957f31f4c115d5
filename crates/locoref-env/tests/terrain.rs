//! `[terrain]`: each kind generates the ground its configuration describes (heights at known
//! points, read back from the simulation's heightfield through MuJoCo's triangulation), laid
//! along the episode's starting heading, the same for the same seed and for every controller;
//! the plane stays the paper's (no key written, no heightfield).

use locoref_env::config::Driver;
use locoref_env::env::LocoEnv;
use locoref_env::terrain::{self, lattice_unit, SlopeDirection, TerrainConfig, TerrainKind};
use locoref_env::SimConfig;
use locoref_model::Go2Model;

fn config(kind: TerrainKind) -> SimConfig {
    SimConfig {
        terrain: TerrainConfig {
            kind,
            length: 10.0,
            back: 3.0,
            width: 4.0,
            ..TerrainConfig::default()
        },
        ..SimConfig::default()
    }
}

/// The ground height (m) at (s, t) from the episode's spawn point along / across its starting
/// heading.
fn ground_at(env: &LocoEnv, s: f64, t: f64) -> f64 {
    let sim = &env.plant().sim;
    let hf = sim.floor_heightfield().expect("a heightfield floor");
    // the spawn point and heading the field was laid along: the geom's pose
    let [w, _, _, z] = hf.quat_w;
    let yaw = 2.0 * z.atan2(w);
    let cfg = &env.config().terrain;
    let centre = 0.5 * (cfg.grid().1 - 1) as f64 * cfg.resolution - cfg.back;
    let (sin, cos) = yaw.sin_cos();
    let start = [hf.pos_w[0] - cos * centre, hf.pos_w[1] - sin * centre];
    let x = start[0] + cos * s - sin * t;
    let y = start[1] + sin * s + cos * t;
    terrain::ground_height_w(sim, x, y).expect("inside the field")
}

fn heading_and_start(env: &LocoEnv) -> (f64, [f64; 2]) {
    let s = env.plant().sim.state();
    (s.rpy().z, [s.pos_w.x, s.pos_w.y])
}

/// The field is laid from the robot's spawn point along its initial heading.
fn assert_laid_along_the_start(env: &LocoEnv) {
    let hf = env.plant().sim.floor_heightfield().unwrap();
    let [w, _, _, z] = hf.quat_w;
    let (yaw, xy) = heading_and_start(env);
    let d = (2.0 * z.atan2(w) - yaw).rem_euclid(std::f64::consts::TAU);
    assert!(
        d.min(std::f64::consts::TAU - d) < 1e-9,
        "field yaw vs heading {yaw}"
    );
    let cfg = &env.config().terrain;
    let centre = 0.5 * (cfg.grid().1 - 1) as f64 * cfg.resolution - cfg.back;
    let (sin, cos) = yaw.sin_cos();
    assert!((hf.pos_w[0] - (xy[0] + cos * centre)).abs() < 1e-9);
    assert!((hf.pos_w[1] - (xy[1] + sin * centre)).abs() < 1e-9);
    // and the physics sees it there: the floor geom's world pose (what collisions use)
    let sim = &env.plant().sim;
    let g = sim.model().ids.floor_geom;
    // SAFETY: geom_xpos/geom_xmat hold ngeom poses; floor_geom is a geom of the model.
    let (xpos, xmat) = unsafe {
        let d = sim.mj_data();
        (
            std::slice::from_raw_parts(d.geom_xpos.add(3 * g), 3).to_vec(),
            std::slice::from_raw_parts(d.geom_xmat.add(9 * g), 9).to_vec(),
        )
    };
    for k in 0..3 {
        assert!((xpos[k] - hf.pos_w[k]).abs() < 1e-9, "geom_xpos {xpos:?}");
    }
    assert!(
        (xmat[0] - cos).abs() < 1e-9 && (xmat[3] - sin).abs() < 1e-9,
        "{xmat:?}"
    );
}

#[test]
fn a_slope_rises_by_its_angle_beyond_the_flat_start() {
    let model = Go2Model::load_default().unwrap();
    for (dir, sign) in [(SlopeDirection::Up, 1.0), (SlopeDirection::Down, -1.0)] {
        let mut cfg = config(TerrainKind::Slope);
        cfg.terrain.angle_deg = 10.0;
        cfg.terrain.direction = dir;
        let env = LocoEnv::new(&model, &cfg, 0, 7);
        assert_laid_along_the_start(&env);
        let tan = 10f64.to_radians().tan();
        let f = cfg.terrain.flat_start;
        for (s, t, want) in [
            (0.0, 0.0, 0.0),
            (0.3, 0.2, 0.0),
            (f + 1.0, 0.0, tan),
            (f + 4.37, -1.1, 4.37 * tan),
            (-(f + 2.0), 0.7, -2.0 * tan),
        ] {
            let h = ground_at(&env, s, t);
            assert!(
                (h - sign * want).abs() < 1e-5,
                "{dir:?} at ({s}, {t}): {h}, expected {}",
                sign * want
            );
        }
    }
}

#[test]
fn steps_rise_by_their_height_every_run() {
    let model = Go2Model::load_default().unwrap();
    for (dir, sign) in [(SlopeDirection::Up, 1.0), (SlopeDirection::Down, -1.0)] {
        let mut cfg = config(TerrainKind::Steps);
        cfg.terrain.step_height = 0.1;
        cfg.terrain.step_run = 0.3;
        cfg.terrain.direction = dir;
        let env = LocoEnv::new(&model, &cfg, 0, 11);
        assert_laid_along_the_start(&env);
        let f = cfg.terrain.flat_start;
        // mid-tread points, a cell away from every riser
        for (s, want) in [
            (0.0, 0.0),
            (f - 0.1, 0.0),
            (f + 0.15, 0.1),
            (f + 0.45, 0.2),
            (f + 3.0 * 0.3 + 0.15, 0.4),
            (-(f + 0.15), -0.1),
            (-(f + 0.75), -0.3),
        ] {
            let h = ground_at(&env, s, 0.4);
            assert!(
                (h - sign * want).abs() < 1e-5,
                "{dir:?} at s = {s}: {h}, expected {}",
                sign * want
            );
        }
    }
}

#[test]
fn rough_ground_has_the_lattice_heights_within_its_amplitude() {
    let model = Go2Model::load_default().unwrap();
    let mut cfg = config(TerrainKind::Rough);
    cfg.terrain.amplitude = 0.04;
    cfg.terrain.cell = 0.2;
    cfg.terrain.resolution = 0.05;
    let env = LocoEnv::new(&model, &cfg, 0, 5);
    assert_laid_along_the_start(&env);
    let seed = env.world().terrain_seed();
    let (a, c, f) = (0.04, 0.2, cfg.terrain.flat_start);
    // the flat square around the spawn point
    assert!(ground_at(&env, 0.0, 0.0).abs() < 1e-6);
    assert!(ground_at(&env, 0.4, -0.3).abs() < 1e-6);
    // lattice nodes past the blend: the node's uniform value in [−a/2, a/2]
    let mut nodes = Vec::new();
    for i in -10..=30 {
        for j in -8..=8 {
            let (s, t) = (i as f64 * c, j as f64 * c);
            if s.abs().max(t.abs()) < f + c || !(-2.9..=6.9).contains(&s) {
                continue;
            }
            let want = a * (lattice_unit(seed, i, j) - 0.5);
            let h = ground_at(&env, s, t);
            assert!((h - want).abs() < 1e-6, "node ({i}, {j}): {h} vs {want}");
            nodes.push(h);
        }
    }
    assert!(nodes.len() > 400, "{}", nodes.len());
    let mean = nodes.iter().sum::<f64>() / nodes.len() as f64;
    let var = nodes.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / nodes.len() as f64;
    // uniform on [−a/2, a/2]: mean 0, σ = a/√12 = 11.5 mm
    assert!(mean.abs() < 0.002, "mean {mean}");
    assert!(
        (var.sqrt() - a / 12f64.sqrt()).abs() < 0.0015,
        "σ {}",
        var.sqrt()
    );
    assert!(nodes.iter().all(|h| h.abs() <= 0.5 * a + 1e-9));
    // between nodes the surface is bilinear: the centre of a lattice cell (a grid point) is the
    // mean of its four corners
    let (i, j) = (12, 3);
    let corner = |di: i64, dj: i64| a * (lattice_unit(seed, i + di, j + dj) - 0.5);
    let want = 0.25 * (corner(0, 0) + corner(1, 0) + corner(0, 1) + corner(1, 1));
    let h = ground_at(&env, (i as f64 + 0.5) * c, (j as f64 + 0.5) * c);
    assert!((h - want).abs() < 1e-6, "{h} vs {want}");
}

fn floor_samples(env: &LocoEnv) -> (Vec<f32>, [f64; 3], [f64; 4]) {
    let hf = env.plant().sim.floor_heightfield().unwrap();
    (hf.data.to_vec(), hf.pos_w, hf.quat_w)
}

#[test]
fn the_same_seed_gives_the_same_ground_for_every_controller() {
    let model = Go2Model::load_default().unwrap();
    for kind in [TerrainKind::Rough, TerrainKind::Slope, TerrainKind::Steps] {
        let cfg = config(kind);
        let a = floor_samples(&LocoEnv::new(&model, &cfg, 0, 21));
        let b = floor_samples(&LocoEnv::new(&model, &cfg, 3, 21));
        assert!(a == b, "{kind:?}: same seed, different ground");
        let mut mpc = cfg.clone();
        mpc.env.driver = Driver::Mpc;
        assert!(
            a == floor_samples(&LocoEnv::new(&model, &mpc, 0, 21)),
            "{kind:?}: the MPC baseline meets another ground"
        );
        let other = floor_samples(&LocoEnv::new(&model, &cfg, 0, 22));
        // another seed: another starting heading for all kinds, other relief for rough ground
        assert!(other.2 != a.2, "{kind:?}: same heading for another seed");
        if kind == TerrainKind::Rough {
            assert!(other.0 != a.0, "rough ground the same for another seed");
        }
    }
}

#[test]
fn each_episode_draws_its_own_rough_ground_deterministically() {
    let model = Go2Model::load_default().unwrap();
    let cfg = config(TerrainKind::Rough);
    let mut env = LocoEnv::new(&model, &cfg, 0, 4);
    let first = (env.world().terrain_seed(), floor_samples(&env).0);
    env.reset(&Default::default());
    let second = (env.world().terrain_seed(), floor_samples(&env).0);
    assert_ne!(first.0, second.0);
    assert!(first.1 != second.1);
    // a re-seeded environment repeats the sequence
    let mut again = LocoEnv::new(&model, &cfg, 0, 99);
    again.reseed(4);
    again.restart();
    assert_eq!(again.world().terrain_seed(), first.0);
    assert!(floor_samples(&again).0 == first.1);
}

#[test]
fn terrain_leaves_the_initial_state_and_the_plane_unchanged() {
    let model = Go2Model::load_default().unwrap();
    let plane = LocoEnv::new(&model, &SimConfig::default(), 0, 8);
    assert!(plane.plant().sim.floor_heightfield().is_none());
    for kind in [TerrainKind::Rough, TerrainKind::Slope, TerrainKind::Steps] {
        let env = LocoEnv::new(&model, &config(kind), 0, 8);
        // the spawn stands on the flat square: the same pose and command as on the plane
        let (p, q) = (plane.plant().sim.state(), env.plant().sim.state());
        assert_eq!(p.pos_w, q.pos_w, "{kind:?}");
        assert_eq!(p.q, q.q, "{kind:?}");
        assert_eq!(plane.command(), env.command(), "{kind:?}");
    }
    // the paper's configuration writes no [terrain]; an override brings it in
    let text = toml::to_string(&SimConfig::default()).unwrap();
    assert!(!text.contains("terrain"), "{text}");
    let c = SimConfig::default()
        .with_overrides(&[
            "terrain.kind=\"slope\"".into(),
            "terrain.angle_deg=20".into(),
            "terrain.direction=down".into(),
        ])
        .unwrap();
    assert_eq!(c.terrain.kind, TerrainKind::Slope);
    assert_eq!(c.terrain.angle_deg, 20.0);
    assert_eq!(c.terrain.direction, SlopeDirection::Down);
    for (set, key) in [
        ("terrain.kind=hills", "kind"),
        ("terrain.angl=3", "angl"),
        ("terrain.cell=0.01", "terrain.cell"),
    ] {
        let e = SimConfig::default()
            .with_overrides(&["terrain.kind=rough".into(), set.into()])
            .unwrap_err();
        assert!(e.contains(key), "{set}: {e}");
    }
    let e = SimConfig::default()
        .with_overrides(&["terrain.kind=slope".into(), "terrain.angle_deg=60".into()])
        .unwrap_err();
    assert!(e.contains("angle_deg"), "{e}");
}

#[test]
fn the_backbone_walks_up_a_gentle_slope() {
    // the plane's controller, nothing terrain-aware: 5° up at 0.5 m/s for 4 s
    let model = Go2Model::load_default().unwrap();
    let mut cfg = config(TerrainKind::Slope);
    cfg.terrain.angle_deg = 5.0;
    cfg.env.noise.enabled = false;
    let spec = locoref_env::EpisodeSpec {
        command: locoref_control::Command {
            vx: 0.5,
            vy: 0.0,
            yaw_rate: 0.0,
        },
        duration: 4.0,
        warmup: 1.0,
        seed: 2,
        disturbance: None,
    };
    let mut end = None;
    let r = locoref_env::run_episode_observed(&model, &cfg, &spec, |plant, _| {
        let s = plant.sim.state();
        let ground = terrain::ground_height_w(&plant.sim, s.pos_w.x, s.pos_w.y);
        end = Some((s.pos_w.z, ground.expect("on the field")));
    });
    assert!(r.survived, "{:?}", r.fall_reason);
    let (z, ground) = end.unwrap();
    // it climbed (≈ 1.5 m along the ramp: 13 cm), but holds its trunk at the plane's world
    // height, so it crouches ever lower on the ramp
    assert!(ground > 0.08, "ground under the trunk {ground}");
    assert!(z - ground < 0.25, "trunk {z}, ground {ground}");
    assert!(r.mean_forward_speed > 0.3, "{}", r.mean_forward_speed);
}

#[test]
fn with_the_ground_followed_the_backbone_keeps_its_height_on_slopes_and_steps() {
    // [controller.ground] on: the body height above the local ground, touchdowns on it
    let model = Go2Model::load_default().unwrap();
    for (kind, dir) in [
        (TerrainKind::Slope, SlopeDirection::Up),
        (TerrainKind::Slope, SlopeDirection::Down),
        (TerrainKind::Steps, SlopeDirection::Up),
    ] {
        let mut cfg = config(kind);
        cfg.terrain.angle_deg = 10.0;
        cfg.terrain.step_height = 0.04;
        cfg.terrain.direction = dir;
        cfg.env.noise.enabled = false;
        cfg.controller.ground.footholds = true;
        cfg.controller.ground.body_height = true;
        let spec = locoref_env::EpisodeSpec {
            command: locoref_control::Command {
                vx: 0.5,
                vy: 0.0,
                yaw_rate: 0.0,
            },
            duration: 4.0,
            warmup: 1.0,
            seed: 2,
            disturbance: None,
        };
        let mut worst: f64 = 0.0;
        let mut end = (0.0, 0.0);
        let r = locoref_env::run_episode_observed(&model, &cfg, &spec, |plant, t| {
            let s = plant.sim.state();
            let ground = terrain::ground_height_w(&plant.sim, s.pos_w.x, s.pos_w.y).unwrap();
            if t > 1.0 {
                worst = worst.max((s.pos_w.z - ground - 0.32).abs());
            }
            end = (s.pos_w.z, ground);
        });
        assert!(r.survived, "{kind:?} {dir:?}: {:?}", r.fall_reason);
        assert!(
            r.mean_forward_speed > 0.4,
            "{kind:?} {dir:?}: {}",
            r.mean_forward_speed
        );
        assert!(end.1.abs() > 0.08, "{kind:?} {dir:?}: ground {}", end.1);
        assert!(
            worst < 0.04,
            "{kind:?} {dir:?}: trunk off its height above ground by {worst}"
        );
    }
}

#[test]
fn feet_touch_the_field_far_from_where_it_was_compiled() {
    // the field is compiled at the origin, axis-aligned (x ∈ ±4.5 m, y ∈ ±2 m here) and moved to
    // each episode's start and heading: MuJoCo must find the feet's contacts anywhere on it
    use locoref_model::constants::nominal_leg_angles;
    use nalgebra::{UnitQuaternion, Vector3};
    let model = Go2Model::load_default().unwrap();
    // rough ground without relief: flat at z = 0, so the robot's pose is easy to script
    let mut cfg = config(TerrainKind::Rough);
    cfg.terrain.amplitude = 0.0;
    let mut env = LocoEnv::new(&model, &cfg, 0, 13);
    let (yaw, start) = heading_and_start(&env);
    let (sin, cos) = yaw.sin_cos();
    // a point of the field outside its compiled footprint
    let (x, y) = [(6.0, 1.5), (6.0, -1.5), (-2.5, 1.5), (-2.5, -1.5)]
        .iter()
        .map(|&(s, t)| (start[0] + cos * s - sin * t, start[1] + sin * s + cos * t))
        .find(|&(x, y)| x.abs() > 5.0 || y.abs() > 2.5)
        .expect("a point outside the compiled footprint");
    let ground = terrain::ground_height_w(&env.plant().sim, x, y).unwrap();
    assert!(ground.abs() < 1e-6);
    let (hip, knee) = nominal_leg_angles(0.30);
    let q = [0.0, hip, knee].repeat(4);
    let sim = &mut env.plant_mut().sim;
    // the feet 5 mm into the ground: place the base, then lower it by the lowest foot's
    // clearance
    let quat = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    let q: [f64; 12] = q.try_into().unwrap();
    let mut base = Vector3::new(x, y, ground + 0.30);
    sim.reset(&base, &quat, &q);
    let feet = sim.model().ids.foot_geom;
    let lowest = feet
        .iter()
        // SAFETY: geom_xpos holds ngeom positions.
        .map(|&f| unsafe { *sim.mj_data().geom_xpos.add(3 * f + 2) })
        .fold(f64::INFINITY, f64::min);
    base.z -= lowest - ground - (locoref_model::constants::FOOT_RADIUS - 0.005);
    sim.reset(&base, &quat, &q);
    let d = sim.mj_data();
    let mut touching = [false; 4];
    for i in 0..d.ncon as usize {
        // SAFETY: ncon valid contacts.
        let c = unsafe { &*d.contact.add(i) };
        if let Some(l) = feet.iter().position(|&f| c.geom.contains(&(f as i32))) {
            touching[l] = true;
        }
    }
    assert_eq!(touching, [true; 4], "at ({x:.2}, {y:.2}), yaw {yaw:.2}");
}

#[test]
fn the_ground_options_are_overrides_that_the_paper_does_not_write() {
    let text = toml::to_string(&SimConfig::default()).unwrap();
    assert!(!text.contains("ground_from_feet") && !text.contains("[controller.ground]"));
    // a configuration that writes [env.estimator] (the robot world's) still writes neither
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robot.toml");
    let robot = SimConfig::load(&path).unwrap();
    let text = toml::to_string(&robot).unwrap();
    assert!(text.contains("[env.estimator]"), "{text}");
    assert!(!text.contains("ground_from_feet") && !text.contains("[controller.ground]"));
    for base in [SimConfig::default(), robot] {
        let c = base
            .with_overrides(&[
                "controller.ground.footholds=true".into(),
                "controller.ground.body_height=true".into(),
                "env.estimator.ground_from_feet=true".into(),
            ])
            .unwrap();
        assert!(c.controller.ground.footholds && c.controller.ground.body_height);
        assert!(c.env.estimator.ground_from_feet);
        let e = base
            .with_overrides(&["controller.ground.max_gradient=-1".into()])
            .unwrap_err();
        assert!(e.contains("max_gradient"), "{e}");
    }
}

/// A mix (`kind = "mix"`): each reset draws a kind, a difficulty under the curriculum level
/// and a direction from the terrain stream; the environment's ground is that draw.
#[test]
fn a_mixed_terrain_draws_its_ground_per_episode_under_the_curriculum() {
    let model = Go2Model::load_default().unwrap();
    let mut cfg = config(TerrainKind::Mix);
    cfg.terrain.angle_deg = 20.0;
    cfg.terrain.step_height = 0.1;
    cfg.terrain.mix.levels = vec![0.0, 1.0];
    cfg.terrain.mix.switch_transitions = vec![1_000];
    cfg.env.random_initial_time = false;
    cfg.env.time_limit = 0.5;
    let flat = |env: &LocoEnv| {
        let d = &env.plant().sim.floor_heightfield().unwrap().data;
        d.iter().all(|&x| x == d[0])
    };
    // level 0 (no transitions yet): every episode is flat ground, whatever kind it drew
    let mut env = LocoEnv::new(&model, &cfg, 0, 5);
    for _ in 0..6 {
        assert_eq!(env.world().episode_ground().scale, 0.0);
        assert!(flat(&env), "{:?}", env.world().episode_ground());
        env.reset(&Default::default());
    }
    // past the switch: the episode's ground is its draw, and the same seed draws the same
    let mut out = locoref_env::env::StepOutput::for_driver(cfg.env.driver);
    let mut run = |seed: u64| {
        let mut env = LocoEnv::new(&model, &cfg, 0, seed);
        let mut seen = Vec::new();
        while seen.len() < 12 {
            env.step(&[0.0; 25], 5_000, &mut out);
            if out.terminated || out.truncated {
                let g = *env.world().episode_ground();
                assert_ne!(g.kind, TerrainKind::Mix);
                // the simulation's ground at a grid point 2.1 m ahead is the draw's
                let want = env.config().terrain.ground_height(&g, 2.1, 0.3);
                assert!((ground_at(&env, 2.1, 0.3) - want).abs() < 1e-3, "{g:?}");
                seen.push((g, floor_samples(&env).0));
            }
        }
        seen
    };
    let a = run(5);
    assert!(a == run(5), "same seed, other ground");
    let kinds: std::collections::BTreeSet<String> =
        a.iter().map(|(g, _)| format!("{:?}", g.kind)).collect();
    assert!(kinds.len() >= 3, "{kinds:?}");
    assert!(a.iter().any(|(g, d)| g.scale > 0.2
        && g.kind != TerrainKind::Plane
        && d.iter().any(|&x| x != d[0])));
    // an evaluation of a mix meets the plane
    assert!(cfg.terrain.for_evaluation().is_plane());
}

#[test]
fn the_terrain_curriculum_config_loads_and_fits_one_compiled_field() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robot-terrain.toml");
    let cfg = SimConfig::load(&path).unwrap();
    let t = &cfg.terrain;
    assert_eq!(t.kind, TerrainKind::Mix);
    t.validate().unwrap();
    let (nrow, ncol) = t.grid();
    assert_eq!((nrow, ncol), (401, 601));
    // its hardest ground: 20° slopes, 10 cm steps, 4 cm relief; the first stage a quarter
    assert_eq!(t.mix.level(0), 0.25);
    assert_eq!(t.mix.level(u64::MAX), 1.0);
    assert!(cfg.controller.ground.footholds && cfg.controller.ground.body_height);
    assert!(cfg.env.estimator.ground_from_feet);
    // the shipped robot policy's world (configs/robot-mix.toml), the ground from the feet added
    let mix = SimConfig::load(&path.with_file_name("robot-mix.toml")).unwrap();
    let mut env = cfg.env.clone();
    env.estimator.ground_from_feet = false;
    assert_eq!(env, mix.env);
}

#[test]
fn with_the_ground_followed_the_mpc_baseline_climbs_a_slope_it_falls_on_without() {
    // configs/mpc-faithful.toml's MPC+WBIC on a 10° ramp up: with [controller.ground] its
    // reference CoM height and its predicted footholds follow the backbone's local ground
    // plane; without them it holds the plane's world height and falls
    let model = Go2Model::load_default().unwrap();
    let faithful =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/mpc-faithful.toml");
    let base = SimConfig::load(&faithful).unwrap();
    let spec = locoref_env::EpisodeSpec {
        command: locoref_control::Command {
            vx: 0.5,
            vy: 0.0,
            yaw_rate: 0.0,
        },
        duration: 5.0,
        warmup: 1.0,
        seed: 2,
        disturbance: None,
    };
    for ground in [false, true] {
        let mut cfg = base.clone();
        cfg.terrain = config(TerrainKind::Slope).terrain;
        cfg.env.driver = Driver::Mpc;
        cfg.env.noise.enabled = false;
        cfg.controller.ground.footholds = ground;
        cfg.controller.ground.body_height = ground;
        let mut worst: f64 = 0.0;
        let mut end = 0.0;
        let r = locoref_env::run_episode_observed(&model, &cfg, &spec, |plant, t| {
            let s = plant.sim.state();
            let g = terrain::ground_height_w(&plant.sim, s.pos_w.x, s.pos_w.y).unwrap();
            if t > 1.0 {
                worst = worst.max((s.pos_w.z - g - 0.32).abs());
            }
            end = g;
        });
        if ground {
            assert!(r.survived, "{:?}", r.fall_reason);
            assert!(r.mean_forward_speed > 0.4, "{}", r.mean_forward_speed);
            assert!(end > 0.15, "climbed only {end} m");
            assert!(worst < 0.05, "trunk off its height above ground by {worst}");
        } else {
            assert!(!r.survived, "the flat reference survived the ramp");
        }
    }
}
