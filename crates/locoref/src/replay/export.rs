//! Writing a [`Recording`]: the self-contained HTML viewer (three.js inlined, trajectories
//! quantized to 16 bits per channel and base64-encoded) and the full-precision trajectory as
//! JSON or CSV for other tools (schema in docs/replay.md).

use super::record::{Frame, Recording};
use serde::Serialize;

/// The page template (placeholders `@@NAME@@`).
const TEMPLATE: &str = include_str!("../../assets/replay/viewer.html");
/// The viewer's style sheet.
const VIEWER_CSS: &str = include_str!("../../assets/replay/viewer.css");
/// The viewer's script (an ES module; imports three.js from the inlined source).
const VIEWER_JS: &str = include_str!("../../assets/replay/viewer.js");
/// three.js r170, `build/three.module.min.js` from the npm package (MIT, see its LICENSE).
pub const THREE_JS: &str = include_str!("../../assets/vendor/three/three.module.min.js");

/// Format tag of the trajectory export.
pub const TRAJECTORY_FORMAT: &str = "locoref-trajectory-v1";

/// Quantization code of a non-finite value.
const NAN_CODE: u16 = u16::MAX;
/// Largest code of a finite value.
const MAX_CODE: f64 = (u16::MAX - 1) as f64;

/// One named time series of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Column name (docs/replay.md lists them with units).
    pub name: String,
    /// One value per frame.
    pub values: Vec<f64>,
}

/// The recording as named columns, in the documented order (time first).
pub fn columns(rec: &Recording) -> Vec<Column> {
    let frames = &rec.frames;
    let mut cols = Vec::new();
    let mut push = |name: String, f: &dyn Fn(&Frame) -> f64| {
        cols.push(Column {
            name,
            values: frames.iter().map(f).collect(),
        })
    };
    push("t".into(), &|f| f.t);
    for (k, n) in ["roll", "pitch", "yaw"].iter().enumerate() {
        push((*n).into(), &|f| f.rpy[k]);
    }
    for (k, n) in ["vx_w", "vy_w", "vz_w"].iter().enumerate() {
        push((*n).into(), &|f| f.vel_w[k]);
    }
    for (k, n) in ["vx_h", "vy_h"].iter().enumerate() {
        push((*n).into(), &|f| f.vel_h[k]);
    }
    for (b, name) in rec.meta.bodies.iter().enumerate() {
        for (k, axis) in ["x", "y", "z"].iter().enumerate() {
            push(format!("{name}_{axis}_w"), &|f| f.bodies[b].pos_w[k]);
        }
        for (k, c) in ["qw", "qx", "qy", "qz"].iter().enumerate() {
            push(format!("{name}_{c}"), &|f| f.bodies[b].quat_wb[k]);
        }
    }
    for (l, leg) in rec.meta.legs.iter().enumerate() {
        type Get = fn(&Frame) -> &[[f64; 3]; 4];
        let vectors: [(&str, Get); 4] = [
            ("foot", |f| &f.foot_w),
            ("foothold", |f| &f.foothold_w),
            ("swing_ref", |f| &f.swing_ref_w),
            ("force", |f| &f.force_w),
        ];
        for (what, get) in vectors {
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                push(format!("{what}_{leg}_{axis}_w"), &|f| get(f)[l][k]);
            }
        }
        push(format!("contact_scheduled_{leg}"), &|f| {
            f64::from(u8::from(f.contact_scheduled[l]))
        });
        push(format!("contact_force_{leg}"), &|f| f.contact_force_n[l]);
    }
    if rec.meta.policy {
        for i in 0..locoref_env::action::ACTION_DIM {
            push(format!("action_{i:02}"), &|f| {
                f.action.map_or(f64::NAN, |a| a[i])
            });
        }
    }
    cols
}

/// Range of one quantized column.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QuantizedColumn {
    /// Column name.
    pub name: String,
    /// Value of code 0.
    pub lo: f64,
    /// Value of code 65534 (65535 marks a non-finite value).
    pub hi: f64,
}

/// Quantizes `values` to 16-bit codes over their finite range: returns (lo, hi, codes); the
/// error of a finite value is at most (hi − lo) / 131068.
pub fn quantize(values: &[f64]) -> (f64, f64, Vec<u16>) {
    let finite = values.iter().copied().filter(|v| v.is_finite());
    let lo = finite.clone().fold(f64::INFINITY, f64::min);
    let hi = finite.fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() {
        return (0.0, 0.0, vec![NAN_CODE; values.len()]);
    }
    let span = hi - lo;
    let codes = values
        .iter()
        .map(|&v| {
            if !v.is_finite() {
                NAN_CODE
            } else if span > 0.0 {
                ((v - lo) / span * MAX_CODE).round().clamp(0.0, MAX_CODE) as u16
            } else {
                0
            }
        })
        .collect();
    (lo, hi, codes)
}

/// The value of a quantization code (NaN for the non-finite code), as the viewer decodes it.
#[cfg(test)]
pub fn dequantize(lo: f64, hi: f64, code: u16) -> f64 {
    if code == NAN_CODE {
        f64::NAN
    } else {
        lo + code as f64 * (hi - lo) / MAX_CODE
    }
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 (RFC 4648, with padding).
pub fn base64_encode(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for chunk in bytes.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= chunk.len() {
                out.push(B64[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// Decodes standard base64 (the inverse of [`base64_encode`]); `None` on a malformed input.
#[cfg(test)]
pub fn base64_decode(text: &str) -> Option<Vec<u8>> {
    let text = text.trim_end_matches('=');
    let mut out = Vec::with_capacity(text.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for c in text.bytes() {
        let v = B64.iter().position(|&x| x == c)? as u32;
        acc = acc << 6 | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits & 0xFF) as u8);
        }
    }
    Some(out)
}

/// The viewer's data block: frame times and the quantized columns (time excluded).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ColumnsHeader {
    /// Number of frames.
    pub frames: usize,
    /// Frame times (s, µs resolution).
    pub times: Vec<f64>,
    /// The columns in the order of the data block.
    pub columns: Vec<QuantizedColumn>,
}

/// Encodes the columns but time: header and base64 of the codes, column-major, little-endian.
pub fn encode_columns(rec: &Recording) -> (ColumnsHeader, String) {
    let cols = columns(rec);
    let mut bytes = Vec::with_capacity(2 * cols.len() * rec.frames.len());
    let mut header = ColumnsHeader {
        frames: rec.frames.len(),
        times: rec
            .frames
            .iter()
            .map(|f| (f.t * 1e6).round() / 1e6)
            .collect(),
        columns: Vec::new(),
    };
    for c in cols.iter().skip(1) {
        let (lo, hi, codes) = quantize(&c.values);
        for q in codes {
            bytes.extend_from_slice(&q.to_le_bytes());
        }
        header.columns.push(QuantizedColumn {
            name: c.name.clone(),
            lo,
            hi,
        });
    }
    (header, base64_encode(&bytes))
}

/// JSON made safe inside a `<script>` element (no `</` or `<!--`).
fn script_json(v: &impl Serialize) -> Result<String, String> {
    let text = serde_json::to_string(v).map_err(|e| e.to_string())?;
    Ok(text.replace("</", "<\\/").replace("<!--", "<\\u0021--"))
}

/// Escapes text for HTML element content.
fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Fills `@@KEY@@` placeholders of `template` in one pass (inserted text is not scanned).
fn fill(template: &str, values: &[(&str, &str)]) -> Result<String, String> {
    let mut out =
        String::with_capacity(template.len() + values.iter().map(|v| v.1.len()).sum::<usize>());
    let mut rest = template;
    while let Some(start) = rest.find("@@") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let end = after
            .find("@@")
            .ok_or_else(|| "viewer template: unterminated placeholder".to_string())?;
        let key = &after[..end];
        let value = values
            .iter()
            .find(|(k, _)| *k == key)
            .ok_or_else(|| format!("viewer template: unknown placeholder @@{key}@@"))?;
        out.push_str(value.1);
        rest = &after[end + 2..];
    }
    out.push_str(rest);
    Ok(out)
}

/// The self-contained HTML replay of `rec`.
pub fn html(rec: &Recording) -> Result<String, String> {
    let (header, data) = encode_columns(rec);
    // the inlined library and viewer sit in <script> elements: they must not close them
    for (name, src) in [("three.js", THREE_JS), ("viewer.js", VIEWER_JS)] {
        if src.contains("</script") || src.contains("<!--") {
            return Err(format!(
                "{name} contains '</script' or '<!--' and cannot be inlined"
            ));
        }
    }
    fill(
        TEMPLATE,
        &[
            ("TITLE", &html_escape(&rec.meta.title)),
            ("CSS", VIEWER_CSS),
            ("META", &script_json(&rec.meta)?),
            ("COLUMNS", &script_json(&header)?),
            ("DATA", &data),
            ("THREE", THREE_JS),
            ("VIEWER", VIEWER_JS),
        ],
    )
}

/// The trajectory as JSON: `{format, meta, columns, rows}` with one row per frame (non-finite
/// values as null).
pub fn trajectory_json(rec: &Recording) -> Result<String, String> {
    let cols = columns(rec);
    let rows: Vec<Vec<Option<f64>>> = (0..rec.frames.len())
        .map(|i| {
            cols.iter()
                .map(|c| Some(c.values[i]).filter(|v| v.is_finite()))
                .collect()
        })
        .collect();
    let v = serde_json::json!({
        "format": TRAJECTORY_FORMAT,
        "meta": rec.meta,
        "columns": cols.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(),
        "rows": rows,
    });
    serde_json::to_string(&v).map_err(|e| e.to_string())
}

/// The trajectory as CSV: `#` comment lines with the episode's facts, a header, one row per
/// frame (an empty field for a non-finite value).
pub fn trajectory_csv(rec: &Recording) -> String {
    let m = &rec.meta;
    let mut out = format!("# {TRAJECTORY_FORMAT}\n# title: {}\n", m.title);
    out.push_str(&format!(
        "# controller: {}\n# command: vx={} vy={} yaw_rate={}\n# seed: {}\n",
        m.controller, m.command[0], m.command[1], m.command[2], m.seed
    ));
    match &m.push {
        Some(p) => out.push_str(&format!(
            "# push: t={} dv_b={},{},{} dv_w={},{},{} mode={}\n",
            p.time, p.dv_b[0], p.dv_b[1], p.dv_b[2], p.dv_w[0], p.dv_w[1], p.dv_w[2], p.mode
        )),
        None => out.push_str("# push: none\n"),
    }
    match &m.fall {
        Some(f) => out.push_str(&format!(
            "# fall: t={} tick_t={} reason={} ({})\n",
            f.time, f.tick_time, f.reason, f.criterion
        )),
        None => out.push_str("# fall: none (survived)\n"),
    }
    let cols = columns(rec);
    let names: Vec<&str> = cols.iter().map(|c| c.name.as_str()).collect();
    out.push_str(&names.join(","));
    out.push('\n');
    for i in 0..rec.frames.len() {
        for (k, c) in cols.iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            let v = c.values[i];
            if v.is_finite() {
                out.push_str(&format!("{v}"));
            }
        }
        out.push('\n');
    }
    out
}
