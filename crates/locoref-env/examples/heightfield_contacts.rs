//! Measures the backbone trotting at 0.8 m/s on the floor plane and on flat heightfields
//! (native convex collision on and off): forward speed, trunk height, and the feet's contacts
//! (count per foot in contact, normals, penetration depth). docs/terrain.md reports its output.
//!
//! `cargo run --release -p locoref-env --example heightfield_contacts [-- --diag] [--trace]`

use locoref_env::episode::{run_episode_observed, EpisodeSpec};
use locoref_env::SimConfig;
use locoref_model::{Go2Model, Heightfield};
use mujoco_rs::mujoco_c as ffi;
use std::sync::Arc;

/// The run whose contacts `--trace` prints (every 20 ms after 2 s).
const TRACED: &str = "cell 0.05 flat, MuJoCo native CCD";

fn relief(cell: f64, amplitude: f64) -> Heightfield {
    let (half_x, half_y) = (6.0, 6.0);
    let ncol = (2.0 * half_x / cell).round() as usize + 1;
    let nrow = (2.0 * half_y / cell).round() as usize + 1;
    let mut hf = Heightfield::flat(nrow, ncol, half_x, half_y);
    // deterministic pseudo-random relief in [0, amplitude]
    let mut x: u64 = 0x9E3779B97F4A7C15;
    for h in hf.heights.iter_mut() {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        *h = amplitude * (x % 1000) as f64 / 999.0;
    }
    hf
}

fn with_native_ccd(mut m: Go2Model, on: bool) -> Go2Model {
    let mj = Arc::get_mut(&mut m.mj).unwrap();
    let bit = ffi::mjtDisableBit::mjDSBL_NATIVECCD as i32;
    unsafe {
        if on {
            mj.ffi_mut().opt.disableflags &= !bit;
        } else {
            mj.ffi_mut().opt.disableflags |= bit;
        }
    }
    m
}

fn measure(name: &str, model: &Go2Model) {
    let trace = std::env::args().any(|a| a == "--trace");
    let cfg = SimConfig::default();
    let spec = EpisodeSpec {
        duration: 5.0,
        seed: 1,
        ..EpisodeSpec::default()
    };
    let (mut z, mut ns) = (0.0, 0usize);
    let (mut ncontacts, mut nfeet_in_contact, mut max_per_foot) = (0usize, 0usize, 0usize);
    let (mut nz_min, mut nz_sum, mut depth_max, mut depth_sum, mut nc_all) =
        (1.0f64, 0.0, 0.0f64, 0.0, 0usize);
    let feet = model.ids.foot_geom;
    let r = run_episode_observed(model, &cfg, &spec, |plant, t| {
        if trace
            && name.contains(TRACED)
            && t > 2.0
            && ((t * 500.0).round() as usize).is_multiple_of(10)
        {
            let s = plant.sim.state();
            let d = plant.sim.mj_data();
            let mut who = String::new();
            for i in 0..d.ncon as usize {
                let c = unsafe { &*d.contact.add(i) };
                if c.dist <= 0.0 && !c.geom.iter().any(|g| feet.iter().any(|f| *f as i32 == *g)) {
                    who.push_str(&format!(" {:?}", c.geom));
                }
            }
            for i in 0..d.ncon as usize {
                let c = unsafe { &*d.contact.add(i) };
                if let Some(leg) = c
                    .geom
                    .iter()
                    .find_map(|g| feet.iter().position(|f| *f as i32 == *g))
                {
                    let mut f = [0.0; 6];
                    unsafe { ffi::mj_contactForce(plant.sim.mj_model(), d, i as i32, &mut f) };
                    who.push_str(&format!(
                        " L{leg}[n {:.2} {:.2} {:.2} d {:.1}mm fn {:.0} p {:.3} {:.3}]",
                        c.frame[0],
                        c.frame[1],
                        c.frame[2],
                        -1e3 * c.dist,
                        f[0],
                        c.pos[0],
                        c.pos[1]
                    ));
                }
            }
            println!(
                "t {t:.2} x {:.3} z {:.3} vx {:.2} pitch {:.3} other contacts{who}",
                s.pos_w.x,
                s.pos_w.z,
                s.vel_w.x,
                s.rpy().y
            );
        }
        if t < spec.warmup {
            return;
        }
        z += plant.sim.state().pos_w.z;
        ns += 1;
        // contacts of the last step (detected at the state before it)
        let d = plant.sim.mj_data();
        let mut per = [0usize; 4];
        for i in 0..d.ncon as usize {
            let c = unsafe { &*d.contact.add(i) };
            let Some(leg) = c
                .geom
                .iter()
                .find_map(|g| feet.iter().position(|f| *f as i32 == *g))
            else {
                continue;
            };
            if c.dist > 0.0 {
                continue; // within the margin, not touching
            }
            per[leg] += 1;
            let nzv = c.frame[2].abs();
            nz_min = nz_min.min(nzv);
            nz_sum += nzv;
            depth_max = depth_max.max(-c.dist);
            depth_sum += -c.dist;
            nc_all += 1;
        }
        for p in per {
            if p > 0 {
                ncontacts += p;
                nfeet_in_contact += 1;
                max_per_foot = max_per_foot.max(p);
            }
        }
    });
    let nc = nc_all.max(1) as f64;
    println!(
        "{name:<40} fall {:?} t {:.2} vx {:.3} m/s  z {:.4} m  contacts/foot {:.2} (max {max_per_foot})  |n_z| mean {:.3} min {:.3}  depth mean {:.2} mm max {:.2} mm",
        r.fall_reason, r.time,
        r.mean_forward_speed,
        z / ns.max(1) as f64,
        ncontacts as f64 / nfeet_in_contact.max(1) as f64,
        nz_sum / nc,
        nz_min,
        1e3 * depth_sum / nc,
        1e3 * depth_max
    );
}

fn stiff_feet(mut m: Go2Model) -> Go2Model {
    let feet = m.ids.foot_geom;
    let mj = Arc::get_mut(&mut m.mj).unwrap();
    unsafe {
        let m = mj.ffi_mut();
        for g in feet {
            let s = m.geom_solimp.add(5 * g);
            for (k, v) in [0.9, 0.95, 0.001, 0.5, 2.0].into_iter().enumerate() {
                *s.add(k) = v;
            }
        }
    }
    m
}

/// Which function collides the feet with the heightfield.
#[derive(Clone, Copy)]
enum Path {
    /// MuJoCo's own (`mjc_ConvexHField`) with native CCD.
    NativeCcd,
    /// MuJoCo's own with native CCD disabled (MPR).
    Mpr,
    /// locoref's surface collider (what `Go2Model::load_heightfield` installs).
    Surface,
}

fn hfield_model(hf: &Heightfield, path: Path, mujoco_own: ffi::mjfCollision) -> Go2Model {
    let m = Go2Model::load_heightfield(hf).unwrap(); // installs the surface collider
    let (h, s) = (
        ffi::mjtGeom::mjGEOM_HFIELD as usize,
        ffi::mjtGeom::mjGEOM_SPHERE as usize,
    );
    unsafe {
        let table = &raw mut ffi::mjCOLLISIONFUNC;
        let f = match path {
            Path::Surface => Some(locoref_model::terrain::sphere_heightfield as _),
            _ => mujoco_own,
        };
        (*table)[h][s] = f;
        (*table)[s][h] = f;
    }
    with_native_ccd(m, !matches!(path, Path::Mpr))
}

fn main() {
    // MuJoCo's own sphere–heightfield function, before locoref's replaces it
    let mujoco_own = unsafe {
        ffi::mjCOLLISIONFUNC[ffi::mjtGeom::mjGEOM_HFIELD as usize]
            [ffi::mjtGeom::mjGEOM_SPHERE as usize]
    };
    let paths = [
        (Path::NativeCcd, "MuJoCo native CCD"),
        (Path::Mpr, "MuJoCo MPR"),
        (Path::Surface, "locoref surface"),
    ];
    measure("plane", &Go2Model::load_default().unwrap());
    if std::env::args().any(|a| a == "--diag") {
        measure(
            "plane, stiff feet",
            &stiff_feet(Go2Model::load_default().unwrap()),
        );
        for cell in [0.05, 0.25] {
            let hf = relief(cell, 0.0);
            for (path, tag) in paths {
                measure(
                    &format!("hfield cell {cell} flat, {tag}"),
                    &hfield_model(&hf, path, mujoco_own),
                );
                let m = stiff_feet(hfield_model(&hf, path, mujoco_own));
                measure(&format!("hfield cell {cell} flat, {tag}, stiff feet"), &m);
            }
        }
        return;
    }
    for cell in [0.05, 0.02] {
        for amp in [0.0, 1e-4, 0.02] {
            let hf = relief(cell, amp);
            for (path, tag) in paths {
                measure(
                    &format!("hfield cell {cell} relief {:.1} mm, {tag}", amp * 1e3),
                    &hfield_model(&hf, path, mujoco_own),
                );
            }
        }
    }
}
