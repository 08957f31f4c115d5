//! Replays of `locoref go2` logs: the robot drawn from what the controller knew — the IMU's
//! orientation, the encoders, and the estimate's horizontal position while walking (held
//! otherwise) with the base height put where the lowest foot touches the floor — in the same
//! viewer as a simulated episode. Footholds, swing targets and WBIC forces are not in the log:
//! the feet stand for them.

use super::record::{base_meta, FallInfo, Frame, Recording, FRAME_DT};
use locoref_go2::log::LogRow;
use locoref_go2::Mode;
use locoref_model::{Go2Model, Go2Sim, PoseProbe};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The recording of a log's ticks (one frame per [`FRAME_DT`] of log time, from the first
/// tick with a reading).
pub fn record_go2_log(
    model: &Go2Model,
    cfg: &locoref_rl::LocorefConfig,
    rows: &[LogRow],
    title: &str,
) -> Result<Recording, String> {
    let rows: Vec<&LogRow> = rows
        .iter()
        .filter(|r| r.mode != Mode::WaitForState)
        .collect();
    let Some(first) = rows.first() else {
        return Err("the log has no tick with a reading (the robot was never heard)".into());
    };
    let t0 = first.t;
    let mut sim = Go2Sim::new(model);
    let mut probe = PoseProbe::new(model);
    let mut poses = Vec::new();
    let mut frames = Vec::new();
    let mut xy = [0.0; 2];
    let ids = &model.ids;
    let r_foot = cfg.controller.legs.foot_radius;
    // frames every FRAME_DT of log time from the first tick, then the last tick
    let mut next = 0u64;
    for (i, r) in rows.iter().enumerate() {
        let t = r.t - t0;
        let on_grid = t + 1e-9 >= next as f64 * FRAME_DT;
        if !on_grid && i + 1 != rows.len() {
            continue;
        }
        next = ((t + 1e-9) / FRAME_DT).floor() as u64 + 1;
        if r.mode == Mode::Walk {
            xy = [r.est_pos[0], r.est_pos[1]];
        }
        let q = UnitQuaternion::from_quaternion(Quaternion::new(
            r.quat[0], r.quat[1], r.quat[2], r.quat[3],
        ));
        sim.reset(&Vector3::new(xy[0], xy[1], 0.0), &q, &r.q);
        probe.body_poses(&sim, &mut poses);
        let lowest = (0..4)
            .map(|l| probe.geom_pos_w(ids.foot_geom[l])[2])
            .fold(f64::INFINITY, f64::min);
        let z = r_foot - lowest;
        for p in poses.iter_mut() {
            p.pos_w[2] += z;
        }
        let foot_w: [[f64; 3]; 4] = std::array::from_fn(|l| {
            let p = probe.geom_pos_w(ids.foot_geom[l]);
            [p[0], p[1], p[2] + z]
        });
        let (roll, pitch, yaw) = q.euler_angles();
        let vel_w = if r.mode == Mode::Walk {
            r.est_vel
        } else {
            [0.0; 3]
        };
        let v_h = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw).inverse() * Vector3::from(vel_w);
        frames.push(Frame {
            t: (t * 1e6).round() * 1e-6,
            bodies: poses[1..].to_vec(),
            rpy: [roll, pitch, yaw],
            vel_w,
            vel_h: [v_h.x, v_h.y],
            foot_w,
            foothold_w: foot_w,
            swing_ref_w: foot_w,
            force_w: [[0.0; 3]; 4],
            contact_scheduled: [true; 4],
            contact_force_n: [0.0; 4],
            action: None,
        });
    }
    let mut meta = base_meta(model, cfg);
    meta.title = title.to_string();
    meta.controller = "locoref go2 (log)".into();
    meta.command = rows
        .iter()
        .find(|r| r.mode == Mode::Walk)
        .map_or([0.0; 3], |r| r.command);
    meta.frames = frames.len();
    meta.end_time = frames.last().map_or(0.0, |f| f.t);
    if let Some(r) = rows.iter().find(|r| r.cause.is_fault()) {
        meta.survived = false;
        meta.fall = Some(FallInfo {
            time: r.t - t0,
            tick_time: r.t - t0,
            reason: r.cause.name().into(),
            criterion: format!("the state machine damped by itself ({})", r.cause.name()),
        });
    }
    Ok(Recording { meta, frames })
}
