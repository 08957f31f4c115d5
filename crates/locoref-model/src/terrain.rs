//! The Go2 on a MuJoCo heightfield instead of the floor plane: the shipped MJCF with its
//! `floor` plane replaced by a `floor` geom of type `hfield` (same material and friction),
//! compiled through the same loader, so every id the controller and environment look up is
//! the same.
//!
//! MuJoCo collides a sphere with a heightfield as with a union of triangular prisms, one convex
//! collision (native CCD or MPR) per prism. The Go2's feet are soft (solimp width 22 mm on a
//! 22 mm sphere) and sink 10–25 mm into the ground while trotting; at such depths the per-prism
//! answers are nonsense (normals out of the prisms' side walls, feet pulled in) and the backbone
//! stalls on a flat heightfield. Loading a heightfield model therefore installs
//! [`sphere_heightfield`] as MuJoCo's sphere–heightfield collision function: it treats the
//! heightfield as the triangulated surface it is and reproduces the plane's contact on flat
//! ground (docs/terrain.md has the measurements). The table entry is process-wide but only
//! sphere–heightfield pairs use it, so the plane model (no heightfield) is never affected.

use crate::{Go2Model, ModelError, GO2_XML};
use mujoco_rs::mujoco_c as ffi;
use std::os::raw::c_int;
use std::sync::Once;

/// The shipped floor plane, replaced by [`Heightfield::mjcf`].
const FLOOR_PLANE: &str = r#"<geom name="floor" type="plane" size="0 0 0.05" material="floor" friction="1.0 0.02 0.01"/>"#;
/// Where the heightfield asset is inserted.
const ASSET_END: &str = "</asset>";

/// A rectangular heightfield centred at the world origin (MuJoCo `<hfield>`): `nrow × ncol`
/// samples over `2·half_x × 2·half_y` metres; sample heights in metres above z = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Heightfield {
    /// Number of rows (samples along y).
    pub nrow: usize,
    /// Number of columns (samples along x).
    pub ncol: usize,
    /// Half extent along x (m).
    pub half_x: f64,
    /// Half extent along y (m).
    pub half_y: f64,
    /// Depth of the solid below z = 0 (m; MuJoCo's hfield `size[3]`).
    pub base_depth: f64,
    /// Sample heights (m), row-major, row 0 at −y; `nrow·ncol` values ≥ 0.
    pub heights: Vec<f64>,
}

impl Heightfield {
    /// A flat heightfield (all heights zero): the same surface as the floor plane, z = 0.
    pub fn flat(nrow: usize, ncol: usize, half_x: f64, half_y: f64) -> Self {
        Self {
            nrow,
            ncol,
            half_x,
            half_y,
            base_depth: 0.1,
            heights: vec![0.0; nrow * ncol],
        }
    }

    /// The largest sample height (m).
    pub fn max_height(&self) -> f64 {
        self.heights.iter().copied().fold(0.0, f64::max)
    }

    /// Checks the sizes and values; the error names what is wrong.
    pub fn validate(&self) -> Result<(), String> {
        if self.nrow < 2 || self.ncol < 2 {
            return Err(format!(
                "heightfield needs at least 2×2 samples, got {}×{}",
                self.nrow, self.ncol
            ));
        }
        if self.heights.len() != self.nrow * self.ncol {
            return Err(format!(
                "heightfield has {} heights, expected nrow·ncol = {}",
                self.heights.len(),
                self.nrow * self.ncol
            ));
        }
        for (name, v) in [
            ("half_x", self.half_x),
            ("half_y", self.half_y),
            ("base_depth", self.base_depth),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "heightfield {name} must be finite and > 0, got {v}"
                ));
            }
        }
        if let Some(h) = self.heights.iter().find(|h| !(h.is_finite() && **h >= 0.0)) {
            return Err(format!(
                "heightfield heights must be finite and >= 0, got {h}"
            ));
        }
        Ok(())
    }

    /// The Go2 MJCF with this heightfield as its floor.
    pub fn mjcf(&self) -> Result<String, ModelError> {
        self.validate().map_err(ModelError::Load)?;
        if !GO2_XML.contains(FLOOR_PLANE) || !GO2_XML.contains(ASSET_END) {
            return Err(ModelError::Missing(
                "the floor plane geom and the <asset> section of assets/go2/go2.xml".into(),
            ));
        }
        // MuJoCo may rescale the elevation data to [0, 1] and scales it by size[2]: give it data
        // already spanning [0, 1], the relief as size[2] and the lowest height as the geom's z,
        // so the surface is at the given heights either way. A flat field keeps size[2] tiny but
        // positive (MuJoCo requires it) and its data all zero.
        let low = self.heights.iter().copied().fold(f64::INFINITY, f64::min);
        let relief = self.max_height() - low;
        let scale = if relief > 0.0 { relief } else { 1e-6 };
        let mut elevation = String::with_capacity(12 * self.heights.len());
        // the `elevation` attribute lists rows image-style, its first row at +y
        for row in self.heights.chunks(self.ncol).rev() {
            for h in row {
                elevation.push_str(&format!("{} ", (h - low) / scale));
            }
        }
        let asset = format!(
            "  <hfield name=\"terrain\" nrow=\"{}\" ncol=\"{}\" size=\"{} {} {} {}\" elevation=\"{}\"/>\n  {ASSET_END}",
            self.nrow,
            self.ncol,
            self.half_x,
            self.half_y,
            scale,
            self.base_depth,
            elevation.trim_end()
        );
        let geom = format!(
            r#"<geom name="floor" type="hfield" hfield="terrain" pos="0 0 {low}" material="floor" friction="1.0 0.02 0.01"/>"#
        );
        Ok(GO2_XML
            .replacen(ASSET_END, &asset, 1)
            .replacen(FLOOR_PLANE, &geom, 1))
    }
}

impl Go2Model {
    /// The Go2 on heightfield `hf` (its `floor` geom a heightfield), with locoref's
    /// sphere–heightfield collision installed (see the module documentation).
    pub fn load_heightfield(hf: &Heightfield) -> Result<Self, ModelError> {
        install_sphere_heightfield_collision();
        Self::load_xml_string(&hf.mjcf()?)
    }

    /// Whether the floor is a heightfield.
    pub fn floor_is_heightfield(&self) -> bool {
        // SAFETY: geom_type has ngeom entries; floor_geom was looked up in this model.
        unsafe {
            *self.mj.ffi().geom_type.add(self.ids.floor_geom) == ffi::mjtGeom::mjGEOM_HFIELD as i32
        }
    }
}

/// The floor heightfield of a simulation as its model holds it: the grid, the elevation scale
/// and the floor geom's pose (a heightfield's surface point of sample (r, k) is, in the geom's
/// frame, `(k·dx − half_x, r·dy − half_y, data[r·ncol + k]·scale)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorHeightfield<'a> {
    /// Number of rows (samples along the geom's y).
    pub nrow: usize,
    /// Number of columns (samples along the geom's x).
    pub ncol: usize,
    /// Half extent along the geom's x (m).
    pub half_x: f64,
    /// Half extent along the geom's y (m).
    pub half_y: f64,
    /// Elevation scale: a sample's height above the geom's origin is `data·scale` (m).
    pub scale: f64,
    /// The floor geom's position, world frame (m).
    pub pos_w: [f64; 3],
    /// The floor geom's orientation, world frame (w, x, y, z).
    pub quat_w: [f64; 4],
    /// Normalized elevation samples in [0, 1], row-major, row 0 at the geom's −y.
    pub data: &'a [f32],
}

impl FloorHeightfield<'_> {
    /// The surface height (world z, m) at the point of the geom's frame (x, y) inside the
    /// field, interpolated on MuJoCo's triangulation; `None` outside it.
    pub fn height_local(&self, x: f64, y: f64) -> Option<f64> {
        let dx = 2.0 * self.half_x / (self.ncol - 1) as f64;
        let dy = 2.0 * self.half_y / (self.nrow - 1) as f64;
        let u = (x + self.half_x) / dx;
        let v = (y + self.half_y) / dy;
        if !(u >= 0.0 && v >= 0.0 && u <= (self.ncol - 1) as f64 && v <= (self.nrow - 1) as f64) {
            return None;
        }
        let k = (u.floor() as usize).min(self.ncol - 2);
        let r = (v.floor() as usize).min(self.nrow - 2);
        let (fu, fv) = (u - k as f64, v - r as f64);
        let h = |r: usize, k: usize| f64::from(self.data[r * self.ncol + k]) * self.scale;
        // MuJoCo's two triangles per cell: (00, 11, 10) above the diagonal, (00, 01, 11) below
        let z = if fv >= fu {
            h(r, k) + fu * (h(r + 1, k + 1) - h(r + 1, k)) + fv * (h(r + 1, k) - h(r, k))
        } else {
            h(r, k) + fu * (h(r, k + 1) - h(r, k)) + fv * (h(r + 1, k + 1) - h(r, k + 1))
        };
        Some(z + self.pos_w[2])
    }
}

impl crate::Go2Sim {
    /// The floor heightfield of this simulation's model, `None` on the plane.
    pub fn floor_heightfield(&self) -> Option<FloorHeightfield<'_>> {
        let m = self.mj_model();
        let g = self.model().ids.floor_geom;
        // SAFETY: geom and hfield arrays sized by the model; floor_geom is a geom of it and,
        // when of type hfield, its dataid an hfield with nrow·ncol samples at its address.
        unsafe {
            if *m.geom_type.add(g) != ffi::mjtGeom::mjGEOM_HFIELD as i32 {
                return None;
            }
            let h = *m.geom_dataid.add(g) as usize;
            let nrow = *m.hfield_nrow.add(h) as usize;
            let ncol = *m.hfield_ncol.add(h) as usize;
            let size = std::slice::from_raw_parts(m.hfield_size.add(4 * h), 4);
            let pos = std::slice::from_raw_parts(m.geom_pos.add(3 * g), 3);
            let quat = std::slice::from_raw_parts(m.geom_quat.add(4 * g), 4);
            Some(FloorHeightfield {
                nrow,
                ncol,
                half_x: size[0],
                half_y: size[1],
                scale: size[2],
                pos_w: [pos[0], pos[1], pos[2]],
                quat_w: [quat[0], quat[1], quat[2], quat[3]],
                data: std::slice::from_raw_parts(
                    m.hfield_data.add(*m.hfield_adr.add(h) as usize),
                    nrow * ncol,
                ),
            })
        }
    }

    /// Places the floor heightfield (this simulation's own model copy; the shared model is
    /// never touched) at `pos_w` turned by `yaw` about world z, and lets `write` fill its
    /// normalized samples (values in [0, 1], `nrow·ncol` of them, row-major); then recomputes
    /// the derived quantities (`mj_forward`). The world body's bounding volume moves with it
    /// (MuJoCo's midphase prunes against the compiled one). Allocation-free once the copy
    /// exists. Errors on the plane, or when the world body has other geoms.
    pub fn set_floor_heightfield(
        &mut self,
        pos_w: [f64; 3],
        yaw: f64,
        write: impl FnOnce(&mut [f32]),
    ) -> Result<(), String> {
        let g = self.model().ids.floor_geom;
        if self.floor_heightfield().is_none() {
            return Err(
                "the floor is a plane, not a heightfield (load the model with \
                        Go2Model::load_heightfield)"
                    .into(),
            );
        }
        {
            let m = self.mj_model();
            // SAFETY: body and bvh arrays sized by the model; body 0 is the world.
            let alone = unsafe {
                *m.body_bvhnum == 1
                    && *m.bvh_nodeid.add(*m.body_bvhadr as usize) == g as i32
                    && *m.body_geomnum == 1
            };
            if !alone {
                return Err(
                    "the floor heightfield can be moved only when it is the world \
                            body's only geom"
                        .into(),
                );
            }
        }
        let m = self.model_mut();
        // SAFETY: the model copy is owned by this simulation; arrays sized by the model, the
        // floor geom is a heightfield (checked above) with nrow·ncol samples at its address.
        unsafe {
            let h = *m.geom_dataid.add(g) as usize;
            let n = (*m.hfield_nrow.add(h) * *m.hfield_ncol.add(h)) as usize;
            let pos = std::slice::from_raw_parts_mut(m.geom_pos.add(3 * g), 3);
            pos.copy_from_slice(&pos_w);
            let quat = std::slice::from_raw_parts_mut(m.geom_quat.add(4 * g), 4);
            quat.copy_from_slice(&[(0.5 * yaw).cos(), 0.0, 0.0, (0.5 * yaw).sin()]);
            // the compiler marks a geom at its body's frame to skip its own pose: not any more
            *m.geom_sameframe.add(g) = 0;
            // the world body's bounding box (its one BVH node, in the world frame: the midphase
            // prunes against it before it reaches the geom) is the compiled pose's: move it to
            // the geom's box at the new pose, centre p + R·c, half sizes |R|·h
            let aabb = std::slice::from_raw_parts(m.geom_aabb.add(6 * g), 6);
            let (c, half) = ([aabb[0], aabb[1], aabb[2]], [aabb[3], aabb[4], aabb[5]]);
            let (sin, cos) = yaw.sin_cos();
            let node =
                std::slice::from_raw_parts_mut(m.bvh_aabb.add(6 * *m.body_bvhadr as usize), 6);
            node[0] = pos_w[0] + cos * c[0] - sin * c[1];
            node[1] = pos_w[1] + sin * c[0] + cos * c[1];
            node[2] = pos_w[2] + c[2];
            node[3] = cos.abs() * half[0] + sin.abs() * half[1];
            node[4] = sin.abs() * half[0] + cos.abs() * half[1];
            node[5] = half[2];
            let data =
                std::slice::from_raw_parts_mut(m.hfield_data.add(*m.hfield_adr.add(h) as usize), n);
            write(data);
            for v in data.iter_mut() {
                *v = if v.is_finite() {
                    v.clamp(0.0, 1.0)
                } else {
                    0.0
                };
            }
        }
        self.forward();
        Ok(())
    }
}

static COLLIDER: Once = Once::new();

/// Installs [`sphere_heightfield`] as MuJoCo's collision function for sphere–heightfield
/// pairs (once per process; [`Go2Model::load_heightfield`] calls it). Models without a
/// heightfield never reach that table entry.
pub fn install_sphere_heightfield_collision() {
    COLLIDER.call_once(|| {
        let h = ffi::mjtGeom::mjGEOM_HFIELD as usize;
        let s = ffi::mjtGeom::mjGEOM_SPHERE as usize;
        // SAFETY: the table is MuJoCo's exported array of collision functions; entries are
        // read by mj_collision only. Written once, before any heightfield model exists.
        unsafe {
            let table = &raw mut ffi::mjCOLLISIONFUNC;
            (*table)[h][s] = Some(sphere_heightfield);
            (*table)[s][h] = Some(sphere_heightfield);
        }
    });
}

/// Most contacts one sphere gets from one heightfield (the deepest point plus creases).
const MAX_CONTACTS: usize = 4;
/// Two face contacts whose normals' cosine exceeds this are one contact (the deeper kept).
const SAME_NORMAL_COS: f64 = 0.95;

type V3 = [f64; 3];
fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn axpy(a: f64, x: V3, y: V3) -> V3 {
    [a * x[0] + y[0], a * x[1] + y[1], a * x[2] + y[2]]
}

/// Closest point of triangle (a, b, c) to p, and whether it lies inside the face (not on an
/// edge or vertex). Voronoi-region test (Ericson, Real-Time Collision Detection, 5.1.5).
fn closest_on_triangle(p: V3, a: V3, b: V3, c: V3) -> (V3, bool) {
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, false);
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, false);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return (axpy(d1 / (d1 - d3), ab, a), false);
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, false);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return (axpy(d2 / (d2 - d6), ac, a), false);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (axpy(w, sub(c, b), b), false);
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (axpy(w, ac, axpy(v, ab, a)), true)
}

/// One candidate contact in the heightfield's frame: signed distance from the surface to the
/// sphere's centre and the unit normal (out of the ground).
#[derive(Clone, Copy)]
struct Candidate {
    dist: f64,
    normal: V3,
}

/// MuJoCo collision function (`mjfCollision`) for a sphere against a heightfield, treating
/// the heightfield as its triangulated surface: the deepest surface point always gives a
/// contact (normal from that point to the sphere's centre, or the face normal when the centre
/// has sunk below a face); a further face whose normal differs from every contact's by more
/// than `acos(SAME_NORMAL_COS)` (a crease) adds one. On a flat heightfield this is exactly the
/// plane's single contact. Contacts within `margin` are reported, as MuJoCo's own.
///
/// # Safety
/// Called by MuJoCo's narrow phase with a valid model and data, geoms `g1`/`g2` a heightfield
/// and a sphere (either order), and room for `mjMAXCONPAIR` contacts at `con`.
pub unsafe extern "C" fn sphere_heightfield(
    m: *const ffi::mjModel,
    d: *mut ffi::mjData,
    con: *mut ffi::mjPreContact,
    g1: c_int,
    g2: c_int,
    margin: f64,
) -> c_int {
    let (m, d) = (&*m, &*d);
    let hfield = ffi::mjtGeom::mjGEOM_HFIELD as i32;
    // MuJoCo orders pairs by geom type (heightfield first); the normal points from g1 to g2.
    let (gh, gs, sign) = if *m.geom_type.add(g1 as usize) == hfield {
        (g1 as usize, g2 as usize, 1.0)
    } else {
        (g2 as usize, g1 as usize, -1.0)
    };
    let hid = *m.geom_dataid.add(gh) as usize;
    let size = std::slice::from_raw_parts(m.hfield_size.add(4 * hid), 4);
    let nrow = *m.hfield_nrow.add(hid) as usize;
    let ncol = *m.hfield_ncol.add(hid) as usize;
    let data = std::slice::from_raw_parts(
        m.hfield_data.add(*m.hfield_adr.add(hid) as usize),
        nrow * ncol,
    );
    let radius = *m.geom_size.add(3 * gs);
    let rot = std::slice::from_raw_parts(d.geom_xmat.add(9 * gh), 9);
    let origin = std::slice::from_raw_parts(d.geom_xpos.add(3 * gh), 3);
    let centre_w = std::slice::from_raw_parts(d.geom_xpos.add(3 * gs), 3);
    // sphere centre in the heightfield's frame: Rᵀ (c − p)
    let dw = [
        centre_w[0] - origin[0],
        centre_w[1] - origin[1],
        centre_w[2] - origin[2],
    ];
    let c = [
        rot[0] * dw[0] + rot[3] * dw[1] + rot[6] * dw[2],
        rot[1] * dw[0] + rot[4] * dw[1] + rot[7] * dw[2],
        rot[2] * dw[0] + rot[5] * dw[1] + rot[8] * dw[2],
    ];
    let reach = radius + margin;
    let (sx, sy, sz) = (size[0], size[1], size[2]);
    if c[0] + reach < -sx || c[0] - reach > sx || c[1] + reach < -sy || c[1] - reach > sy {
        return 0;
    }
    if c[2] - reach > sz {
        return 0;
    }
    let dx = 2.0 * sx / (ncol - 1) as f64;
    let dy = 2.0 * sy / (nrow - 1) as f64;
    let cell = |v: f64, s: f64, step: f64, n: usize| -> usize {
        (((v + s) / step).floor().max(0.0) as usize).min(n - 2)
    };
    let (c0, c1) = (
        cell(c[0] - reach, sx, dx, ncol),
        cell(c[0] + reach, sx, dx, ncol),
    );
    let (r0, r1) = (
        cell(c[1] - reach, sy, dy, nrow),
        cell(c[1] + reach, sy, dy, nrow),
    );
    let vertex = |r: usize, k: usize| -> V3 {
        [
            k as f64 * dx - sx,
            r as f64 * dy - sy,
            data[r * ncol + k] as f64 * sz,
        ]
    };

    let mut best: Option<Candidate> = None;
    let mut faces = [Candidate {
        dist: 0.0,
        normal: [0.0; 3],
    }; MAX_CONTACTS];
    let mut nfaces = 0;
    for r in r0..=r1 {
        for k in c0..=c1 {
            let (v00, v01, v10, v11) = (
                vertex(r, k),
                vertex(r, k + 1),
                vertex(r + 1, k),
                vertex(r + 1, k + 1),
            );
            for tri in [[v00, v11, v10], [v00, v01, v11]] {
                let n = cross(sub(tri[1], tri[0]), sub(tri[2], tri[0]));
                let len = dot(n, n).sqrt();
                let n_t = if n[2] >= 0.0 {
                    [n[0] / len, n[1] / len, n[2] / len]
                } else {
                    [-n[0] / len, -n[1] / len, -n[2] / len]
                };
                let (q, interior) = closest_on_triangle(c, tri[0], tri[1], tri[2]);
                let above = dot(sub(c, tri[0]), n_t);
                let cand = if interior {
                    // the face's own plane: signed, so a centre sunk below the face still
                    // gets pushed out along the face normal
                    Candidate {
                        dist: above,
                        normal: n_t,
                    }
                } else {
                    if above < 0.0 {
                        continue; // below the face, outside it: a neighbouring face answers
                    }
                    let off = sub(c, q);
                    let dist = dot(off, off).sqrt();
                    let normal = if dist > 1e-12 {
                        [off[0] / dist, off[1] / dist, off[2] / dist]
                    } else {
                        n_t
                    };
                    Candidate { dist, normal }
                };
                if cand.dist - radius >= margin {
                    continue;
                }
                if best.is_none_or(|b| cand.dist < b.dist) {
                    best = Some(cand);
                }
                if interior {
                    // keep the deepest face per normal direction
                    if let Some(f) = faces[..nfaces]
                        .iter_mut()
                        .find(|f| dot(f.normal, cand.normal) > SAME_NORMAL_COS)
                    {
                        if cand.dist < f.dist {
                            *f = cand;
                        }
                    } else if nfaces < MAX_CONTACTS {
                        faces[nfaces] = cand;
                        nfaces += 1;
                    }
                }
            }
        }
    }
    let Some(best) = best else {
        return 0;
    };
    let mut out = [best; MAX_CONTACTS];
    let mut n = 1;
    for f in &faces[..nfaces] {
        if n < MAX_CONTACTS
            && out[..n]
                .iter()
                .all(|o| dot(o.normal, f.normal) <= SAME_NORMAL_COS)
        {
            out[n] = *f;
            n += 1;
        }
    }
    let to_world = |v: V3| -> V3 {
        [
            rot[0] * v[0] + rot[1] * v[1] + rot[2] * v[2],
            rot[3] * v[0] + rot[4] * v[1] + rot[5] * v[2],
            rot[6] * v[0] + rot[7] * v[1] + rot[8] * v[2],
        ]
    };
    for (i, cand) in out[..n].iter().enumerate() {
        let pc = &mut *con.add(i);
        pc.dist = cand.dist - radius;
        // midway between the sphere's surface and the ground, as MuJoCo's plane–sphere
        let pos = axpy(-(radius + 0.5 * pc.dist), cand.normal, c);
        let pw = to_world(pos);
        let nw = to_world(cand.normal);
        pc.pos = [pw[0] + origin[0], pw[1] + origin[1], pw[2] + origin[2]];
        pc.normal = [sign * nw[0], sign * nw[1], sign * nw[2]];
        pc.tangent = [0.0; 3];
    }
    n as c_int
}
