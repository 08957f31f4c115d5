//! Diagnostics of one backbone episode on `[terrain]`: every 0.2 s the trunk's height above the
//! ground, the controller's local ground there, roll/pitch, forward speed and the contacts
//! other than the feet'. `cargo run --release -p locoref-env --example terrain_probe -- [seed]
//! [vx] [key=value ...]` (the keys are configuration overrides, e.g. terrain.kind=slope).

use locoref_control::{Command, References};
use locoref_env::episode::Plant;
use locoref_env::{terrain, SimConfig};
use locoref_model::Go2Model;
use rand::SeedableRng;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seed: u64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(0);
    let vx: f64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0.8);
    let sets: Vec<String> = args.iter().skip(2).cloned().collect();
    let cfg = SimConfig::default()
        .with_overrides(&sets)
        .expect("overrides");
    let model = Go2Model::load_default().expect("model");
    let mut plant = Plant::new(&model, &cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    plant.reset_random(&cfg, &mut rng, 0.0);
    plant.reset_terrain(&cfg, terrain::draw_seed(&mut terrain::terrain_rng(seed)));
    let cmd = Command {
        vx,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let refs = References::neutral(125.0, cfg.controller.gait.nominal_phase_increment);
    let dt = model.timestep();
    let ids = model.ids.clone();
    for k in 0..(10.0 / dt) as usize {
        plant.tick(&cmd, &refs);
        let detail = std::env::var("PROBE_FROM")
            .ok()
            .and_then(|v| v.parse::<f64>().ok())
            .is_some_and(|t0| (t0..t0 + 0.3).contains(&(k as f64 * dt)));
        if detail {
            let d = plant.sim.mj_data();
            let mut per_foot = [(0usize, 0.0f64); 4];
            for i in 0..d.ncon as usize {
                // SAFETY: ncon valid contacts.
                let c = unsafe { &*d.contact.add(i) };
                if let Some(l) = ids
                    .foot_geom
                    .iter()
                    .position(|&f| c.geom.contains(&(f as i32)))
                {
                    per_foot[l].0 += 1;
                    per_foot[l].1 = per_foot[l].1.min(c.dist);
                }
            }
            let p = plant.snapshot.foot_pos_w[1];
            let gz = terrain::ground_height_w(&plant.sim, p.x, p.y).unwrap_or(f64::NAN);
            let info = plant.backbone().info();
            println!(
                "  {:.3} FL above {:+.4} contacts {:?} sched {:?} target-z-g {:+.3}",
                k as f64 * dt,
                p.z - gz,
                per_foot,
                info.contact,
                info.foothold_w[1].z
                    - terrain::ground_height_w(
                        &plant.sim,
                        info.foothold_w[1].x,
                        info.foothold_w[1].y
                    )
                    .unwrap_or(f64::NAN)
            );
        }
        if k % 100 != 0 {
            continue;
        }
        let s = plant.sim.state();
        let g = terrain::ground_height_w(&plant.sim, s.pos_w.x, s.pos_w.y).unwrap_or(f64::NAN);
        let lg = plant.backbone().ground().height_at(s.pos_w.x, s.pos_w.y);
        let rpy = s.rpy();
        let d = plant.sim.mj_data();
        let mut others = Vec::new();
        for i in 0..d.ncon as usize {
            // SAFETY: ncon valid contacts.
            let c = unsafe { &*d.contact.add(i) };
            let foot = ids.foot_geom.iter().any(|&f| c.geom.contains(&(f as i32)));
            if !foot && c.dist < 0.0 {
                others.push(format!("{:?}", c.geom));
            }
        }
        let feet: Vec<String> = plant
            .snapshot
            .foot_pos_w
            .iter()
            .map(|p| {
                let gz = terrain::ground_height_w(&plant.sim, p.x, p.y).unwrap_or(f64::NAN);
                format!("{:+.3}", p.z - gz)
            })
            .collect();
        println!(
            "t {:5.2}  z-g {:.3}  local-g err {:+.3}  roll {:+.2} pitch {:+.2}  vz {:+.2} feet-above-ground {}  other contacts {:?}",
            k as f64 * dt,
            s.pos_w.z - g,
            lg - g,
            rpy.x,
            rpy.y,
            s.vel_w.z,
            feet.join(" "),
            others
        );
        if plant.fall_reason(&cfg).is_some() {
            println!("fell: {:?}", plant.fall_reason(&cfg));
            break;
        }
    }
}
