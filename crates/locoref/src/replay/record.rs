//! Recording an episode for replay: body poses from MuJoCo's kinematics, the controller's
//! references (planned footholds, swing targets, WBIC contact forces, scheduled contacts), the
//! measured contacts, base attitude and speed, and a policy's action, at a fixed frame rate.

use locoref_env::action::{channel_name, sanitize, ACTION_DIM};
use locoref_env::config::ActionGroup;
use locoref_env::episode::Plant;
use locoref_model::constants::PAPER_LEGS;
use locoref_model::{BodyPose, GeomInfo, GeomShape, Go2Model, PoseProbe};
use nalgebra::{UnitQuaternion, Vector3};
use serde::Serialize;

/// Frame interval of a replay (s): 100 Hz, every fifth 2 ms tick.
pub const FRAME_DT: f64 = 0.01;

/// Vertical contact force above which a foot counts as in contact in the gait diagram (N).
pub const CONTACT_FORCE_THRESHOLD: f64 = 1.0;

/// One recorded instant.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Episode time (s).
    pub t: f64,
    /// World pose of every body but the world itself, in body-id order (base first).
    pub bodies: Vec<BodyPose>,
    /// Base roll, pitch, yaw (rad).
    pub rpy: [f64; 3],
    /// Base velocity, world frame (m/s).
    pub vel_w: [f64; 3],
    /// Base forward and lateral speed in the heading frame (m/s).
    pub vel_h: [f64; 2],
    /// Foot-sphere centres, world frame, paper leg order (m).
    pub foot_w: [[f64; 3]; 4],
    /// Planned touchdown point of each swing foot (its position while in stance), world (m).
    pub foothold_w: [[f64; 3]; 4],
    /// Swing-foot reference position of the last tick (stance: the foot), world (m).
    pub swing_ref_w: [[f64; 3]; 4],
    /// WBIC's optimized contact force per foot, world frame (N; zero in swing).
    pub force_w: [[f64; 3]; 4],
    /// Contacts the gait scheduler prescribed in the last tick.
    pub contact_scheduled: [bool; 4],
    /// Measured contact force per foot, its world-z magnitude (N).
    pub contact_force_n: [f64; 4],
    /// The clipped (and ablation-masked) 25-D action in force, for a policy.
    pub action: Option<[f64; ACTION_DIM]>,
}

/// The push of an episode, as applied.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PushInfo {
    /// Time it was applied (s).
    pub time: f64,
    /// Velocity change, body frame at onset (m/s).
    pub dv_b: [f64; 3],
    /// The same change in the world frame (m/s).
    pub dv_w: [f64; 3],
    /// "velocity_jump" (instantaneous, eq. 10) or "force_pulse".
    pub mode: String,
    /// Duration of a force pulse (s); 0 for a velocity jump.
    pub pulse_duration: f64,
}

/// The fall that ended an episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FallInfo {
    /// Fall time as the episode's result reports it (s; a policy step's end for the
    /// environment, the tick for the backbone loop).
    pub time: f64,
    /// Time of the tick at which the criterion fired: the last frame (s).
    pub tick_time: f64,
    /// The criterion's key ("roll", "pitch", "base_contact", "non_finite", ...).
    pub reason: String,
    /// The criterion in words, with its threshold.
    pub criterion: String,
}

/// Where an evaluation episode came from and what its cache says.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalSource {
    /// Results folder.
    pub results: String,
    /// Instance (training seed or fixed controller name).
    pub instance: String,
    /// Cell label, e.g. "left 3.500 m/s".
    pub cell: String,
    /// Episode index in the cell.
    pub episode: u32,
    /// Whether the cached episode survived.
    pub cached_survived: bool,
    /// Cached fall reason.
    pub cached_fall_reason: Option<String>,
    /// Cached fall time (s).
    pub cached_fall_time: Option<f64>,
}

/// A geom as the viewer draws it: the model's [`GeomInfo`] with `body` re-indexed into
/// [`ReplayMeta::bodies`] (body id − 1).
pub type ViewerGeom = GeomInfo;

/// Everything about an episode that is not a time series.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayMeta {
    /// Format tag of the replay data ("locoref-replay-v1").
    pub format: &'static str,
    /// One-line title.
    pub title: String,
    /// Controller display name.
    pub controller: String,
    /// Whether a policy drove (the action channels are recorded).
    pub policy: bool,
    /// Command (vx m/s, vy m/s, yaw rate rad/s).
    pub command: [f64; 3],
    /// Episode seed.
    pub seed: u64,
    /// Frame interval (s).
    pub frame_dt: f64,
    /// Number of frames.
    pub frames: usize,
    /// Time of the last frame (s).
    pub end_time: f64,
    /// Whether the episode ended without a fall.
    pub survived: bool,
    /// The push, if one was applied.
    pub push: Option<PushInfo>,
    /// The fall, if any.
    pub fall: Option<FallInfo>,
    /// The evaluation episode this is, if it is one.
    pub eval: Option<EvalSource>,
    /// Nominal base height (m).
    pub nominal_height: f64,
    /// Roll and pitch fall thresholds (rad).
    pub max_roll_pitch: [f64; 2],
    /// Leg names, paper order.
    pub legs: [&'static str; 4],
    /// Names of the recorded bodies (all but the world, body-id order).
    pub bodies: Vec<String>,
    /// The robot's geoms (the floor excluded).
    pub geoms: Vec<ViewerGeom>,
    /// Foot-sphere radius (m).
    pub foot_radius: f64,
    /// Action channel names (empty without a policy).
    pub action_names: Vec<String>,
    /// Normal force above which a foot counts as in contact (N).
    pub contact_force_threshold: f64,
    /// locoref version that wrote the file.
    pub locoref_version: &'static str,
    /// The ground when it is a heightfield (`[terrain]`); absent on the plane.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub terrain: Option<TerrainMesh>,
}

/// Most samples of a recorded heightfield (a finer field is recorded at every n-th sample).
pub const MAX_TERRAIN_SAMPLES: usize = 250_000;

/// The episode's heightfield as the viewer draws it: a grid in the floor geom's frame, turned
/// by `yaw` about z and placed at `pos_w`; sample (r, k) lies at
/// `(origin[0] + k·step[0], origin[1] + r·step[1])` of that frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainMesh {
    /// Rows (along the geom's y).
    pub nrow: usize,
    /// Columns (along the geom's x).
    pub ncol: usize,
    /// The first sample's place in the geom's frame (m).
    pub origin: [f64; 2],
    /// Spacing of the recorded samples along the geom's x and y (m).
    pub step: [f64; 2],
    /// The geom's position, world frame (m).
    pub pos_w: [f64; 3],
    /// The geom's yaw (rad).
    pub yaw: f64,
    /// Heights above `pos_w`'s z in millimetres, row-major, row 0 at the geom's −y.
    pub heights_mm: Vec<i32>,
}

impl TerrainMesh {
    /// The heightfield floor of `sim`, `None` on the plane; a grid of more than
    /// [`MAX_TERRAIN_SAMPLES`] samples is recorded at every n-th row and column.
    pub fn of(sim: &locoref_model::Go2Sim) -> Option<Self> {
        let hf = sim.floor_heightfield()?;
        let mut stride = 1;
        while hf.nrow.div_ceil(stride) * hf.ncol.div_ceil(stride) > MAX_TERRAIN_SAMPLES {
            stride += 1;
        }
        let (nrow, ncol) = (hf.nrow.div_ceil(stride), hf.ncol.div_ceil(stride));
        let mut heights_mm = Vec::with_capacity(nrow * ncol);
        for r in (0..hf.nrow).step_by(stride) {
            for k in (0..hf.ncol).step_by(stride) {
                let h = f64::from(hf.data[r * hf.ncol + k]) * hf.scale;
                heights_mm.push((h * 1000.0).round() as i32);
            }
        }
        let [w, _, _, z] = hf.quat_w;
        let cell = |half: f64, n: usize| 2.0 * half / (n - 1) as f64 * stride as f64;
        Some(Self {
            nrow,
            ncol,
            origin: [-hf.half_x, -hf.half_y],
            step: [cell(hf.half_x, hf.ncol), cell(hf.half_y, hf.nrow)],
            pos_w: hf.pos_w,
            yaw: 2.0 * z.atan2(w),
            heights_mm,
        })
    }
}

/// A recorded episode: its frames and what is known about it.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// Episode facts.
    pub meta: ReplayMeta,
    /// Frames in time order: every [`FRAME_DT`] from 0, then the last tick if it is between.
    pub frames: Vec<Frame>,
}

/// Collects [`Frame`]s from an episode's per-tick observer.
pub struct Recorder {
    model: Go2Model,
    probe: PoseProbe,
    poses: Vec<BodyPose>,
    frames: Vec<Frame>,
    /// The last observed tick when it was not on the frame grid (kept for the final frame).
    pending: Option<Frame>,
    /// Base orientation at every observed time (for the push's world direction).
    base_quat: Vec<(f64, UnitQuaternion<f64>)>,
    ablations: Option<Vec<ActionGroup>>,
    /// The episode's heightfield, taken at the first observation.
    terrain: Option<TerrainMesh>,
    /// Whether the first observation has been taken.
    observed: bool,
}

impl Recorder {
    /// A recorder for `model`; `policy_ablations` is `Some` (the ablated action groups) when a
    /// policy of the 25-D structured action drives, so its actions are recorded as the
    /// environment applies them.
    pub fn new(model: &Go2Model, policy_ablations: Option<Vec<ActionGroup>>) -> Self {
        Self {
            model: model.clone(),
            probe: PoseProbe::new(model),
            poses: Vec::new(),
            frames: Vec::new(),
            pending: None,
            base_quat: Vec::new(),
            ablations: policy_ablations,
            terrain: None,
            observed: false,
        }
    }

    /// The observer: call at t = 0 and after every tick with the plant, the raw action in
    /// force (if any) and the episode time.
    pub fn observe(&mut self, plant: &Plant, raw_action: Option<&[f32]>, t: f64) {
        let t = (t * 1e6).round() * 1e-6;
        if !self.observed {
            self.observed = true;
            self.terrain = TerrainMesh::of(&plant.sim);
        }
        let s = plant.sim.state();
        self.base_quat.push((t, s.quat_wb));
        let on_grid = t + 1e-9 >= self.frames.len() as f64 * FRAME_DT;
        let frame = self.frame(plant, raw_action, t);
        if on_grid {
            self.frames.push(frame);
            self.pending = None;
        } else {
            self.pending = Some(frame);
        }
    }

    fn frame(&mut self, plant: &Plant, raw_action: Option<&[f32]>, t: f64) -> Frame {
        self.probe.body_poses(&plant.sim, &mut self.poses);
        let s = plant.sim.state();
        let rpy = s.rpy();
        let v_h = UnitQuaternion::from_euler_angles(0.0, 0.0, rpy.z).inverse() * s.vel_w;
        let ids = &self.model.ids;
        let foot_w: [[f64; 3]; 4] =
            std::array::from_fn(|l| self.probe.geom_pos_w(ids.foot_geom[l]));
        let c = plant.backbone();
        // Before the controller's first tick (t = 0) it has no references yet: the feet stand.
        let started = t > 0.0;
        let info = c.info();
        let arr = |v: &Vector3<f64>| [v.x, v.y, v.z];
        let action = match (&self.ablations, raw_action) {
            (Some(ab), Some(raw)) if raw.len() == ACTION_DIM => {
                let mut a = [0.0; ACTION_DIM];
                // a non-finite action ends the episode before it acts: record zeros for it
                let _ = sanitize(raw, ab, &mut a);
                Some(a)
            }
            (Some(_), _) => Some([0.0; ACTION_DIM]),
            (None, _) => None,
        };
        Frame {
            t,
            bodies: self.poses[1..].to_vec(),
            rpy: [rpy.x, rpy.y, rpy.z],
            vel_w: arr(&s.vel_w),
            vel_h: [v_h.x, v_h.y],
            foot_w,
            foothold_w: std::array::from_fn(|l| {
                if started {
                    arr(&info.foothold_w[l])
                } else {
                    foot_w[l]
                }
            }),
            swing_ref_w: std::array::from_fn(|l| {
                if started && !info.contact[l] {
                    arr(&c.targets().swing_pos_w[l])
                } else {
                    foot_w[l]
                }
            }),
            force_w: std::array::from_fn(|l| {
                if started {
                    arr(&c.wbic_output().f_w[l])
                } else {
                    [0.0; 3]
                }
            }),
            contact_scheduled: if started { info.contact } else { [true; 4] },
            contact_force_n: {
                let mut c = locoref_model::LegContacts::default();
                plant.sim.leg_contacts(&mut c);
                c.foot_force_z
            },
            action,
        }
    }

    /// Base orientation at the observation closest to `t`.
    fn base_quat_at(&self, t: f64) -> UnitQuaternion<f64> {
        self.base_quat
            .iter()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .map(|q| q.1)
            .unwrap_or_else(UnitQuaternion::identity)
    }

    /// The world-frame change of a body-frame velocity change applied at `t` (the state the
    /// push saw is the observation at its time).
    pub fn dv_w(&self, t: f64, dv_b: [f64; 3]) -> [f64; 3] {
        let v = self.base_quat_at(t) * Vector3::from(dv_b);
        [v.x, v.y, v.z]
    }

    /// Ends the recording: the last tick becomes the final frame if it lies between frames.
    pub fn finish(mut self, mut meta: ReplayMeta) -> Recording {
        if let Some(p) = self.pending.take() {
            self.frames.push(p);
        }
        meta.frames = self.frames.len();
        meta.end_time = self.frames.last().map_or(0.0, |f| f.t);
        if let Some(f) = &mut meta.fall {
            f.tick_time = meta.end_time;
        }
        if meta.policy {
            meta.action_names = (0..ACTION_DIM).map(channel_name).collect();
        }
        meta.terrain = self.terrain.take();
        Recording {
            meta,
            frames: self.frames,
        }
    }
}

/// The viewer's geoms of `model`: every geom of a body other than the world, with its body
/// index into the recorded bodies (body id − 1).
pub fn viewer_geoms(model: &Go2Model) -> Vec<ViewerGeom> {
    model
        .geoms()
        .into_iter()
        .filter(|g: &GeomInfo| g.body > 0 && g.shape != GeomShape::Other)
        .map(|g| ViewerGeom {
            body: g.body - 1,
            ..g
        })
        .collect()
}

/// The criterion of fall `reason` in words, with its threshold from `cfg`.
pub fn fall_criterion(reason: &str, cfg: &locoref_rl::LocorefConfig) -> String {
    let t = &cfg.termination;
    match reason {
        "roll" => format!("|roll| > {:.2} rad", t.max_roll),
        "pitch" => format!("|pitch| > {:.2} rad", t.max_pitch),
        "base_contact" | "basecontact" => format!(
            "base contact force > {:.1} N (the body touched the ground)",
            t.max_base_contact_force
        ),
        "non_finite" | "nonfinite" => "non-finite simulator state".into(),
        "non_finite_action" => "non-finite policy action".into(),
        "no_onset" => "the disturbance onset never came (the gait stalled)".into(),
        other => other.to_string(),
    }
}

/// A meta block with the episode-independent fields filled (frames, end time and the fall's
/// tick time are set by [`Recorder::finish`]).
pub fn base_meta(model: &Go2Model, cfg: &locoref_rl::LocorefConfig) -> ReplayMeta {
    ReplayMeta {
        format: "locoref-replay-v1",
        title: String::new(),
        controller: String::new(),
        policy: false,
        command: [0.0; 3],
        seed: 0,
        frame_dt: FRAME_DT,
        frames: 0,
        end_time: 0.0,
        survived: true,
        push: None,
        fall: None,
        eval: None,
        nominal_height: cfg.controller.body.nominal_height,
        max_roll_pitch: [cfg.termination.max_roll, cfg.termination.max_pitch],
        legs: PAPER_LEGS,
        bodies: model.body_names()[1..].to_vec(),
        geoms: viewer_geoms(model),
        foot_radius: cfg.controller.legs.foot_radius,
        action_names: Vec::new(),
        contact_force_threshold: CONTACT_FORCE_THRESHOLD,
        locoref_version: env!("CARGO_PKG_VERSION"),
        terrain: None,
    }
}

/// World position of a point given in body `body`'s frame, from a recorded frame: what the
/// viewer computes to place a geom (quaternions w, x, y, z).
#[cfg(test)]
pub fn point_in_world(frame: &Frame, body: usize, p_b: [f64; 3]) -> [f64; 3] {
    let pose = &frame.bodies[body];
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
        pose.quat_wb[0],
        pose.quat_wb[1],
        pose.quat_wb[2],
        pose.quat_wb[3],
    ));
    let p = Vector3::from(pose.pos_w) + q * Vector3::from(p_b);
    [p.x, p.y, p.z]
}
