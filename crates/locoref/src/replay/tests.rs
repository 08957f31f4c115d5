//! Exporter tests: recorded poses are the simulator's, push and fall times are the episode
//! result's, the HTML and trajectory files carry every frame.

use super::export::{self, base64_decode, base64_encode, columns, dequantize, quantize};
use super::record::{point_in_world, Recorder, FRAME_DT};
use super::{parse_cell, record_run};
use crate::Driven;
use locoref_control::types::DynamicsSnapshot;
use locoref_env::episode::{run_episode, run_episode_observed, Disturbance, EpisodeSpec};
use locoref_eval::env_runner::ControllerKind;
use locoref_eval::EvalError;
use locoref_model::{DynamicsEvaluator, Go2Model};
use locoref_rl::LocorefConfig;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

fn fixed(kind: ControllerKind) -> Driven {
    let mut cfg = LocorefConfig::default();
    kind.apply(&mut cfg);
    Driven {
        name: kind.name().into(),
        cfg,
        policy: None,
    }
}

fn pushed(duration: f64, dv_b: [f64; 3], time: f64) -> EpisodeSpec {
    EpisodeSpec {
        duration,
        seed: 0,
        disturbance: Some(Disturbance {
            time,
            dv_b: Vector3::from(dv_b),
        }),
        ..EpisodeSpec::default()
    }
}

fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
}

/// Quaternions equal up to sign.
fn same_rotation(a: &[f64; 4], b: &[f64; 4], tol: f64) -> bool {
    let neg: Vec<f64> = b.iter().map(|v| -v).collect();
    close(a, b, tol) || close(a, &neg, tol)
}

#[test]
fn recorded_poses_are_go2sim_body_poses_and_recording_changes_nothing() {
    let model = Go2Model::load_default().unwrap();
    let d = fixed(ControllerKind::Backbone);
    let spec = pushed(1.6, [0.0, 1.0, 0.0], 1.0);
    let mut recorder = Recorder::new(&model, None);
    // the independent references, per observed time: MuJoCo's forward kinematics on a copy of
    // the simulator (every body), the state's base pose, the dynamics evaluator's feet
    let mut refs = Vec::new();
    let mut dynamics = DynamicsEvaluator::new(&model);
    let r = run_episode_observed(&model, &d.cfg, &spec, |plant, t| {
        recorder.observe(plant, None, t);
        let mut copy = plant.sim.clone();
        copy.forward();
        let bodies: Vec<_> = (1..model.nbody()).map(|b| copy.body_pose_w(b)).collect();
        let state = plant.sim.state();
        let mut snap = DynamicsSnapshot::default();
        dynamics.evaluate(&state, &mut snap);
        refs.push((t, bodies, state, snap.foot_pos_w));
    });
    let meta = super::record::base_meta(&model, &d.cfg);
    let rec = recorder.finish(meta);
    assert!(r.survived);
    assert_eq!(rec.frames.len(), 161, "0..=1.6 s at 100 Hz");
    // the recorder only reads the simulation: the episode is bit-identical without it
    assert_eq!(run_episode(&model, &d.cfg, &spec), r);
    let calf = |leg: usize| model.ids.calf_body[leg] - 1;
    let foot_pos_b = |leg: usize| {
        let g = model.geoms()[model.ids.foot_geom[leg]].clone();
        assert_eq!(g.body, model.ids.calf_body[leg]);
        g.pos_b
    };
    for (k, f) in rec.frames.iter().enumerate() {
        assert!(
            (f.t - k as f64 * FRAME_DT).abs() < 1e-9,
            "frame {k} at {}",
            f.t
        );
        let (_, bodies, state, feet) = refs
            .iter()
            .find(|(t, ..)| (t - f.t).abs() < 1e-9)
            .expect("every frame is an observed tick");
        assert_eq!(f.bodies.len(), bodies.len());
        for (b, (got, want)) in f.bodies.iter().zip(bodies).enumerate() {
            assert!(
                close(&got.pos_w, &want.pos_w, 1e-12),
                "t={} body {b}: {got:?} vs {want:?}",
                f.t
            );
            assert!(
                same_rotation(&got.quat_wb, &want.quat_wb, 1e-12),
                "body {b}"
            );
        }
        // the base body is the free joint's pose in the state
        let base = &f.bodies[0];
        assert!(close(&base.pos_w, state.pos_w.as_slice(), 1e-12));
        let q = state.quat_wb.quaternion();
        assert!(same_rotation(&base.quat_wb, &[q.w, q.i, q.j, q.k], 1e-12));
        for (leg, foot) in feet.iter().enumerate() {
            // the feet, and the viewer's composition of calf pose and foot-geom offset
            assert!(close(&f.foot_w[leg], foot.as_slice(), 1e-9), "foot {leg}");
            let composed = point_in_world(f, calf(leg), foot_pos_b(leg));
            assert!(
                close(&composed, foot.as_slice(), 1e-9),
                "t={} leg {leg}: {composed:?} vs {foot:?}",
                f.t
            );
        }
    }
}

#[test]
fn push_and_fall_times_are_the_episode_result() {
    let model = Go2Model::load_default().unwrap();
    // MPC+WBIC falls after a 2.5 m/s left push (seed 0), the backbone recovers
    let spec = pushed(3.0, [0.0, 2.5, 0.0], 1.2);
    let (rec, r) = record_run(&model, &mut fixed(ControllerKind::Mpc), &spec);
    assert!(!r.survived, "{r:?}");
    let fall = rec.meta.fall.as_ref().expect("a fall");
    assert_eq!(fall.time, r.time);
    assert_eq!(fall.tick_time, r.time);
    assert_eq!(rec.frames.last().unwrap().t, r.time);
    assert_eq!(
        serde_json::to_value(r.fall_reason.unwrap()).unwrap(),
        serde_json::json!(fall.reason)
    );
    assert!(fall.criterion.contains("rad") || fall.criterion.contains('N'));
    let expected_frames = (r.time / FRAME_DT + 1e-6).floor() as usize
        + 1
        + usize::from(
            (r.time / FRAME_DT).fract() > 1e-6 && (r.time / FRAME_DT).fract() < 1.0 - 1e-6,
        );
    assert_eq!(rec.frames.len(), expected_frames);
    assert_eq!(rec.meta.frames, rec.frames.len());
    assert_eq!(rec.meta.end_time, r.time);
    let push = rec.meta.push.as_ref().expect("a push");
    assert_eq!(Some(push.time), r.disturbance_time);
    assert!((push.time - 1.2).abs() < 1e-9);
    // Δv_w is Δv_b rotated by the base orientation the push saw (the frame at its time), and
    // the base velocity jumps by it between that frame and the next
    let k = rec
        .frames
        .iter()
        .position(|f| (f.t - push.time).abs() < 1e-9)
        .unwrap();
    let q = rec.frames[k].bodies[0].quat_wb;
    let r_wb = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
    let dv_w = r_wb * Vector3::from(push.dv_b);
    assert!(close(&push.dv_w, dv_w.as_slice(), 1e-9));
    let jump = Vector3::from(rec.frames[k + 1].vel_w) - Vector3::from(rec.frames[k].vel_w);
    assert!(
        jump.dot(&dv_w.normalize()) > 0.7 * 2.5,
        "velocity jump {jump:?} vs Δv_w {dv_w:?}"
    );
    // the backbone survives the same push: no fall, every frame
    let (rec, r) = record_run(&model, &mut fixed(ControllerKind::Backbone), &spec);
    assert!(r.survived && rec.meta.fall.is_none() && rec.meta.survived);
    assert_eq!(rec.frames.len(), 301);
    assert_eq!(rec.meta.push.as_ref().map(|p| p.time), r.disturbance_time);
}

/// The text of the `<script>` element with `id`.
fn script_text<'a>(html: &'a str, id: &str) -> &'a str {
    let open = html.find(&format!("id=\"{id}\">")).unwrap() + id.len() + 6;
    let close = open + html[open..].find("</script>").unwrap();
    &html[open..close]
}

#[test]
fn html_carries_every_frame_within_quantization_and_stays_small() {
    let model = Go2Model::load_default().unwrap();
    // a 10 s episode: the size the issue asks for (≤ 2 MB)
    let spec = pushed(10.0, [0.0, 2.5, 0.0], 1.2);
    let (rec, _) = record_run(&model, &mut fixed(ControllerKind::Backbone), &spec);
    let html = export::html(&rec).unwrap();
    eprintln!("10 s backbone replay: {} bytes", html.len());
    assert!(html.len() <= 2_000_000, "{} bytes", html.len());
    assert!(html.contains(export::THREE_JS));
    let meta: serde_json::Value =
        serde_json::from_str(&script_text(&html, "replay-meta").replace("<\\/", "</")).unwrap();
    assert_eq!(meta["frames"], 1001);
    assert_eq!(meta["push"]["time"], 1.2);
    let header: serde_json::Value =
        serde_json::from_str(script_text(&html, "replay-columns")).unwrap();
    let bytes = base64_decode(script_text(&html, "replay-data").trim()).unwrap();
    let cols = columns(&rec);
    let n = rec.frames.len();
    assert_eq!(header["frames"], n);
    assert_eq!(bytes.len(), 2 * n * (cols.len() - 1));
    for (k, f) in rec.frames.iter().enumerate() {
        assert!((header["times"][k].as_f64().unwrap() - f.t).abs() < 1e-6);
    }
    for (j, c) in cols.iter().skip(1).enumerate() {
        let h = &header["columns"][j];
        assert_eq!(h["name"], c.name.as_str());
        let (lo, hi) = (h["lo"].as_f64().unwrap(), h["hi"].as_f64().unwrap());
        let tol = (hi - lo) / 65534.0 * 0.5 + 1e-12;
        for (i, &v) in c.values.iter().enumerate() {
            let o = 2 * (j * n + i);
            let got = dequantize(lo, hi, u16::from_le_bytes([bytes[o], bytes[o + 1]]));
            assert!((got - v).abs() <= tol, "{} frame {i}: {got} vs {v}", c.name);
        }
    }
}

#[test]
fn trajectory_files_list_every_frame_at_full_precision() {
    let model = Go2Model::load_default().unwrap();
    let spec = pushed(2.0, [0.0, 2.5, 0.0], 1.2);
    let (rec, _) = record_run(&model, &mut fixed(ControllerKind::Mpc), &spec);
    let cols = columns(&rec);
    let csv = export::trajectory_csv(&rec);
    let mut lines = csv.lines().filter(|l| !l.starts_with('#'));
    let names: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        names,
        cols.iter().map(|c| c.name.as_str()).collect::<Vec<_>>()
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), rec.frames.len());
    for (i, row) in rows.iter().enumerate() {
        for (c, v) in cols.iter().zip(row) {
            assert_eq!(c.values[i], *v, "{}", c.name);
        }
    }
    assert!(csv.contains("# fall: t=") && csv.contains("reason=roll"));
    let v: serde_json::Value =
        serde_json::from_str(&export::trajectory_json(&rec).unwrap()).unwrap();
    assert_eq!(v["format"], export::TRAJECTORY_FORMAT);
    assert_eq!(v["rows"].as_array().unwrap().len(), rec.frames.len());
    assert_eq!(v["columns"].as_array().unwrap().len(), cols.len());
    assert_eq!(v["meta"]["fall"]["reason"], "roll");
    let last = rec.frames.len() - 1;
    assert_eq!(v["rows"][last][0].as_f64().unwrap(), rec.frames[last].t);
}

#[test]
fn quantization_and_base64_round_trip() {
    for (plain, b64) in [
        ("", ""),
        ("f", "Zg=="),
        ("fo", "Zm8="),
        ("foo", "Zm9v"),
        ("foobar", "Zm9vYmFy"),
    ] {
        assert_eq!(base64_encode(plain.as_bytes()), b64);
        assert_eq!(base64_decode(b64).unwrap(), plain.as_bytes());
    }
    let bytes: Vec<u8> = (0..=255u8)
        .chain((0..100).map(|i| (i * 37 % 251) as u8))
        .collect();
    assert_eq!(base64_decode(&base64_encode(&bytes)).unwrap(), bytes);
    assert!(base64_decode("a*b=").is_none());
    let values = [0.5, -2.0, f64::NAN, 3.25, 1.0];
    let (lo, hi, codes) = quantize(&values);
    assert_eq!((lo, hi), (-2.0, 3.25));
    assert_eq!(codes[1], 0);
    assert_eq!(codes[3], 65534);
    assert!(dequantize(lo, hi, codes[2]).is_nan());
    for (v, q) in values.iter().zip(&codes) {
        if v.is_finite() {
            assert!((dequantize(lo, hi, *q) - v).abs() <= 5.25 / 65534.0 / 2.0 + 1e-12);
        }
    }
    let (lo, hi, codes) = quantize(&[7.0, 7.0]);
    assert_eq!((lo, hi, codes), (7.0, 7.0, vec![0, 0]));
    assert_eq!(dequantize(7.0, 7.0, 0), 7.0);
}

#[test]
fn cells_parse_or_say_what_is_wrong() {
    let c = parse_cell("left:3.5").unwrap();
    assert_eq!(c.label(), "left 3.500 m/s");
    assert!(parse_cell("undisturbed").unwrap().direction.is_none());
    assert!(parse_cell("Back:1").is_ok());
    for (bad, says) in [
        ("left", "DIRECTION:MAGNITUDE"),
        ("sideways:1", "unknown direction"),
        ("left:fast", "not a magnitude"),
        ("left:-1", "positive"),
    ] {
        let e = parse_cell(bad).unwrap_err();
        assert!(
            matches!(&e, EvalError::InvalidArgument { name: "cell", reason } if reason.contains(says)),
            "{bad}: {e}"
        );
    }
}

#[test]
fn a_replay_on_terrain_records_its_heightfield_and_the_plane_none() {
    use super::record::{base_meta, TerrainMesh};
    let model = Go2Model::load_default().unwrap();
    let spec = EpisodeSpec {
        duration: 0.1,
        seed: 3,
        ..EpisodeSpec::default()
    };
    let mut d = fixed(ControllerKind::Backbone);
    let plane = {
        let mut rec = Recorder::new(&model, None);
        run_episode_observed(&model, &d.cfg, &spec, |p, t| rec.observe(p, None, t));
        rec.finish(base_meta(&model, &d.cfg))
    };
    assert!(plane.meta.terrain.is_none());
    assert!(!serde_json::to_string(&plane.meta)
        .unwrap()
        .contains("terrain"));
    d.cfg.sim.terrain.kind = locoref_env::terrain::TerrainKind::Steps;
    d.cfg.sim.terrain.step_height = 0.1;
    let mut sim = None;
    let rec = {
        let mut rec = Recorder::new(&model, None);
        run_episode_observed(&model, &d.cfg, &spec, |p, t| {
            rec.observe(p, None, t);
            sim.get_or_insert_with(|| p.sim.clone());
        });
        rec.finish(base_meta(&model, &d.cfg))
    };
    let t: TerrainMesh = rec.meta.terrain.clone().expect("a heightfield");
    let want = TerrainMesh::of(sim.as_ref().unwrap()).unwrap();
    assert_eq!(t, want);
    let (nrow, ncol) = d.cfg.terrain.grid();
    assert_eq!((t.nrow, t.ncol), (nrow, ncol));
    assert_eq!(t.heights_mm.len(), nrow * ncol);
    // the staircase's treads, 0.1 m apart, are in the recorded heights (relative to the lowest)
    let lo = *t.heights_mm.iter().min().unwrap();
    let hi = *t.heights_mm.iter().max().unwrap();
    assert_eq!((hi - lo) % 100, 0, "{lo}..{hi}");
    assert!(t.heights_mm.iter().all(|h| (h - lo) % 100 == 0));
}
