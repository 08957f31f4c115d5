//! A whole supervised episode: a policy acting through the environment's interface, measured
//! like a backbone episode.

use super::{LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput};
use crate::config::SimConfig;
use crate::episode::{EpisodeMeter, EpisodeResult, EpisodeSpec, FallReason, Plant};
use locoref_model::Go2Model;

/// Runs one episode of `spec` in the controller-in-the-loop environment with the action from
/// `act(observation, action)` at every policy step (a trained policy supervising the backbone,
/// or driving the joints under `driver = "joint"`), and measures it like
/// [`crate::episode::run_episode`]. `cfg` should be an evaluation variant (the observation
/// noise it sets is what the policy sees); the figures are sampled at the policy rate, `observe(plant, t)` is called at the start (t = 0) and after
/// every 2 ms tick (as in [`crate::episode::run_episode_observed`]), the tick of a fall
/// included.
pub fn run_supervised_episode(
    model: &Go2Model,
    cfg: &SimConfig,
    spec: &EpisodeSpec,
    act: &mut dyn FnMut(&[f32], &mut [f32]),
    mut observe: impl FnMut(&Plant, f64),
) -> EpisodeResult {
    let mut cfg = cfg.clone();
    cfg.env.time_limit = spec.duration + 1.0;
    let mut env = LocoEnv::new(model, &cfg, 0, spec.seed);
    env.reset(&ResetOptions {
        command: Some(spec.command),
        disturbance: spec.disturbance.map(|d| ScheduledDisturbance {
            time: d.time,
            dv_b: d.dv_b,
            at_gait_cycles: None,
        }),
        theta0: Some(0.0),
    });
    let dt = cfg.controller.gait.dt * cfg.env.ticks_per_step as f64;
    let steps = (spec.duration / dt).round() as usize;
    let mut meter = EpisodeMeter::new(&env.plant().sim.state(), cfg.controller.body.nominal_height);
    let mut out = StepOutput::default();
    let mut action = vec![0.0f32; env.action_dim()];
    let (mut done, mut fall) = (0usize, None);
    let mut end = env.plant().sim.state();
    observe(env.plant(), 0.0);
    for k in 0..steps {
        act(env.observation(), &mut action);
        env.step_observed(&action, 0, &mut out, &mut observe);
        done = k + 1;
        if out.error.is_some() {
            fall = Some(FallReason::NonFinite);
            break;
        }
        if out.terminated {
            fall = out.fall_reason;
            break;
        }
        let t = done as f64 * dt;
        end = env.plant().sim.state();
        let m = env.metered_torques();
        meter.sample(&end, m.tau, m.qp_solved, t > spec.warmup);
        if out.truncated {
            break;
        }
    }
    let mut r = meter.finish(&end, done, dt, model.total_mass(), fall);
    r.disturbance_time = env.disturbed_at();
    r
}
