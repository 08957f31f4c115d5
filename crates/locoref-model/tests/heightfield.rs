//! The Go2 on a heightfield: the model variant keeps every id, and locoref's sphere–heightfield
//! collision gives the plane's contact on flat ground, one contact per face direction in a
//! crease, and pushes a sunk sphere back out along the face normal.

use locoref_model::constants::nominal_leg_angles;
use locoref_model::terrain::install_sphere_heightfield_collision;
use locoref_model::{Go2Model, Go2Sim, Heightfield};
use mujoco_rs::mujoco_c as ffi;
use mujoco_rs::prelude::*;
use nalgebra::{UnitQuaternion, Vector3};

/// (dist, pos, normal) of each foot's contacts at `sim`'s current state.
/// One contact: distance (m, negative in penetration), position and normal (world).
type Contact = (f64, [f64; 3], [f64; 3]);

fn foot_contacts(sim: &Go2Sim) -> Vec<Vec<Contact>> {
    let d = sim.mj_data();
    let feet = sim.model().ids.foot_geom;
    let mut out = vec![Vec::new(); 4];
    for i in 0..d.ncon as usize {
        // SAFETY: contact has ncon valid entries.
        let c = unsafe { &*d.contact.add(i) };
        if let Some(leg) = feet.iter().position(|&f| c.geom.contains(&(f as i32))) {
            let n = [c.frame[0], c.frame[1], c.frame[2]];
            out[leg].push((c.dist, c.pos, n));
        }
    }
    out
}

fn pressed_stance(model: &Go2Model) -> Go2Sim {
    let (hip, knee) = nominal_leg_angles(0.32);
    let q = [
        0.0,
        hip,
        knee,
        0.05,
        hip,
        knee,
        -0.05,
        hip + 0.1,
        knee,
        0.0,
        hip,
        knee - 0.1,
    ];
    let mut sim = Go2Sim::new(model);
    // low enough that every foot is pressed a few millimetres into the ground
    sim.reset(
        &Vector3::new(0.013, -0.021, 0.305),
        &UnitQuaternion::from_euler_angles(0.02, -0.03, 0.4),
        &q,
    );
    sim
}

#[test]
fn a_flat_heightfield_gives_each_foot_the_planes_contact() {
    let plane = Go2Model::load_default().unwrap();
    let hfield = Go2Model::load_heightfield(&Heightfield::flat(81, 61, 2.0, 1.5)).unwrap();
    assert_eq!(
        plane.ids, hfield.ids,
        "same ids: only the floor geom's type differs"
    );
    assert!(hfield.floor_is_heightfield());
    let a = foot_contacts(&pressed_stance(&plane));
    let b = foot_contacts(&pressed_stance(&hfield));
    for leg in 0..4 {
        assert_eq!(a[leg].len(), 1, "plane, leg {leg}: {:?}", a[leg]);
        assert_eq!(b[leg].len(), 1, "heightfield, leg {leg}: {:?}", b[leg]);
        let ((da, pa, na), (db, pb, nb)) = (a[leg][0], b[leg][0]);
        assert!(da < 0.0, "leg {leg} is pressed in: {da}");
        assert!((da - db).abs() < 1e-12, "leg {leg}: dist {da} vs {db}");
        for k in 0..3 {
            assert!(
                (pa[k] - pb[k]).abs() < 1e-12,
                "leg {leg}: pos {pa:?} vs {pb:?}"
            );
            assert!(
                (na[k] - nb[k]).abs() < 1e-12,
                "leg {leg}: normal {na:?} vs {nb:?}"
            );
        }
    }
}

/// A free sphere of radius 0.022 m over a 2 × 2 m heightfield of 3 columns, its middle column
/// `mid` m high and the outer ones `side` m high (a ridge or a valley along y).
fn sphere_over(side: f64, mid: f64, centre: [f64; 3]) -> Vec<(f64, [f64; 3])> {
    install_sphere_heightfield_collision();
    let top = side.max(mid).max(1e-6);
    let elev = |h: f64| h / top;
    let row = format!("{} {} {}", elev(side), elev(mid), elev(side));
    let xml = format!(
        r#"<mujoco><asset><hfield name="h" nrow="2" ncol="3" size="1 1 {top} 0.1"
        elevation="{row} {row}"/></asset><worldbody><geom type="hfield" hfield="h"/>
        <body pos="{} {} {}"><freejoint/><geom type="sphere" size="0.022"/></body>
        </worldbody></mujoco>"#,
        centre[0], centre[1], centre[2]
    );
    let m = MjModel::from_xml_string(&xml).unwrap();
    let mut d = MjData::new(&m);
    // SAFETY: data of this model.
    unsafe { ffi::mj_forward(m.ffi(), d.ffi_mut()) };
    let d = d.ffi();
    (0..d.ncon as usize)
        .map(|i| {
            // SAFETY: contact has ncon valid entries.
            let c = unsafe { &*d.contact.add(i) };
            (c.dist, [c.frame[0], c.frame[1], c.frame[2]])
        })
        .collect()
}

#[test]
fn a_valley_gives_one_contact_per_face_and_a_ridge_one_contact() {
    // valley: faces sloping down to x = 0 from both sides (0.5 m over 1 m)
    let c = sphere_over(0.5, 0.0, [0.0, 0.0, 0.02]);
    assert_eq!(c.len(), 2, "{c:?}");
    let slope = (0.5f64).atan();
    for (dist, n) in &c {
        assert!(*dist < 0.0);
        assert!((n[2] - slope.cos()).abs() < 1e-9, "normal {n:?}");
        assert!(n[1].abs() < 1e-12);
    }
    assert!(
        (c[0].1[0] + c[1].1[0]).abs() < 1e-9,
        "mirror normals: {c:?}"
    );
    // ridge: the crest line is the deepest point; one contact, straight up
    let c = sphere_over(0.0, 0.5, [0.0, 0.3, 0.5 + 0.02]);
    assert_eq!(c.len(), 1, "{c:?}");
    let (dist, n) = c[0];
    assert!((dist - (0.02 - 0.022)).abs() < 1e-7, "{dist}");
    assert!((n[2] - 1.0).abs() < 1e-9, "{n:?}");
}

#[test]
fn a_sphere_sunk_below_the_surface_is_pushed_out_along_the_face_normal() {
    // flat at z = 0; centre 5 mm below it
    let c = sphere_over(0.0, 0.0, [0.3, 0.2, -0.005]);
    assert_eq!(c.len(), 1, "{c:?}");
    let (dist, n) = c[0];
    assert!((dist - (-0.005 - 0.022)).abs() < 1e-7, "{dist}");
    assert_eq!(n, [0.0, 0.0, 1.0]);
}

#[test]
fn the_compiled_surface_is_at_the_given_heights() {
    for heights in [
        vec![0.02, 0.03, 0.04, 0.02, 0.05, 0.02],
        vec![0.0, 0.01, 0.0, 0.0, 0.0, 0.0],
        vec![0.03; 6],
    ] {
        let hf = Heightfield {
            heights: heights.clone(),
            ..Heightfield::flat(2, 3, 1.0, 0.5)
        };
        let model = Go2Model::load_heightfield(&hf).unwrap();
        let m = model.mj.ffi();
        let g = model.ids.floor_geom;
        // SAFETY: the floor geom is a heightfield of this model; arrays sized by the model.
        unsafe {
            let hid = *m.geom_dataid.add(g) as usize;
            let size = std::slice::from_raw_parts(m.hfield_size.add(4 * hid), 4);
            let data = m.hfield_data.add(*m.hfield_adr.add(hid) as usize);
            let z0 = *m.geom_pos.add(3 * g + 2);
            for (i, h) in heights.iter().enumerate() {
                let z = z0 + *data.add(i) as f64 * size[2];
                assert!((z - h).abs() < 1e-7, "{heights:?}: sample {i} at {z}");
            }
        }
    }
}

#[test]
fn bad_heightfields_are_errors_naming_the_problem() {
    let mut hf = Heightfield::flat(3, 3, 1.0, 1.0);
    hf.heights.pop();
    assert!(
        hf.validate().unwrap_err().contains("9"),
        "{:?}",
        hf.validate()
    );
    let mut hf = Heightfield::flat(3, 3, 1.0, 1.0);
    hf.heights[4] = -0.01;
    assert!(hf.validate().unwrap_err().contains(">= 0"));
    let hf = Heightfield::flat(1, 3, 1.0, 1.0);
    assert!(hf.validate().unwrap_err().contains("2×2"));
    let mut hf = Heightfield::flat(3, 3, 1.0, 1.0);
    hf.half_x = 0.0;
    assert!(Go2Model::load_heightfield(&hf).is_err());
}
