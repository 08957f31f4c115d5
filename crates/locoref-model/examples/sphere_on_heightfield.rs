//! Runs docs/terrain/sphere-on-heightfield.xml (the reproduction model for MuJoCo's
//! sphere–heightfield contacts) on the plane, on the heightfield with native CCD and with MPR,
//! all with MuJoCo's own collision functions, and prints the sphere's travel, sinkage and
//! contacts after 1 s. `cargo run --release -p locoref-model --example sphere_on_heightfield`

use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;

const XML: &str = include_str!("../../../docs/terrain/sphere-on-heightfield.xml");

fn run(name: &str, xml: &str) {
    let m = MjModel::from_xml_string(xml).unwrap();
    let mut d = MjData::new(&m);
    // SAFETY: model and data of the same model; key 0 exists.
    unsafe {
        ffi::mj_resetDataKeyframe(m.ffi(), d.ffi_mut(), 0);
        ffi::mj_forward(m.ffi(), d.ffi_mut());
    }
    let (mut min_nz, mut max_con) = (1.0f64, 0);
    for _ in 0..500 {
        d.step();
        let dd = d.ffi();
        max_con = max_con.max(dd.ncon);
        for i in 0..dd.ncon as usize {
            // SAFETY: contact has ncon valid entries.
            let c = unsafe { &*dd.contact.add(i) };
            if c.dist < 0.0 {
                min_nz = min_nz.min(c.frame[2].abs());
            }
        }
    }
    let dd = d.ffi();
    // SAFETY: qpos and qvel have 2 entries (slide x, slide z).
    let (qpos, qvel) = unsafe {
        (
            std::slice::from_raw_parts(dd.qpos, 2),
            std::slice::from_raw_parts(dd.qvel, 2),
        )
    };
    println!(
        "{name:<28} after 1 s: travelled {:.3} m, vx {:.3} m/s, centre {:.1} mm above the ground (radius 22 mm), up to {max_con} contacts, min |n_z| {min_nz:.3}",
        qpos[0],
        qvel[0],
        1e3 * (0.02 + qpos[1])
    );
}

/// The contacts MuJoCo reports with the sphere held still at `x`, centre height `z`.
fn contacts_at(name: &str, xml: &str, x: f64, z: f64) {
    let m = MjModel::from_xml_string(xml).unwrap();
    let mut d = MjData::new(&m);
    // SAFETY: qpos has 2 entries; data of this model.
    unsafe {
        let dd = d.ffi_mut();
        *dd.qpos = x;
        *dd.qpos.add(1) = z - 0.02;
        ffi::mj_forward(m.ffi(), dd);
    }
    let dd = d.ffi();
    let mut s = String::new();
    for i in 0..dd.ncon as usize {
        // SAFETY: contact has ncon valid entries.
        let c = unsafe { &*dd.contact.add(i) };
        s.push_str(&format!(
            " [n ({:.2} {:.2} {:.2}) depth {:.1} mm]",
            c.frame[0],
            c.frame[1],
            c.frame[2],
            -1e3 * c.dist
        ));
    }
    println!(
        "{name:<28} centre at x {x}, {:.1} mm above the surface:{s}",
        1e3 * z
    );
}

fn main() {
    let plane = XML
        .replace(
            r#"<geom name="floor" type="hfield" hfield="flat" friction="1.0 0.02 0.01"/>"#,
            "",
        )
        .replace("<!-- <geom", "<geom")
        .replace("/> -->", "/>");
    run("plane", &plane);
    run("heightfield, native CCD", XML);
    let mpr = XML.replace(
        r#"impratio="100"/>"#,
        r#"impratio="100"><flag nativeccd="disable"/></option>"#,
    );
    run("heightfield, MPR", &mpr);
    // held still, pressed as a trotting foot is (8 mm on the plane, 14 mm mean; 28 mm at most)
    for z in [0.012, 0.008, 0.002, -0.002] {
        for x in [0.0125, 0.0] {
            contacts_at("plane", &plane, x, z);
            contacts_at("heightfield, native CCD", XML, x, z);
            contacts_at("heightfield, MPR", &mpr, x, z);
        }
    }
}
