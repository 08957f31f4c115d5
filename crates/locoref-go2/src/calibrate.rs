//! The foot contact sensors' calibration (`[go2.foot_force]`) from two `--log` files: one of
//! the robot hung up (every foot in the air: each sensor's offset) and one of it standing
//! still in `stand` (the four carry the weight: the scale, one for the four sensors, which are
//! the same part; how the weight divides among the feet need not be known).

use crate::config::FootForceConfig;
use crate::log::LogRow;
use crate::machine::Mode;

/// Fewest readings each log must give.
pub const MIN_ROWS: usize = 100;

/// Fewest sensor units a standing foot must read above its offset.
pub const MIN_LOAD_UNITS: f64 = 1.0;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The median reading of each foot over the valid rows `keep` selects; an error names `what`
/// when there are too few or the log has no foot sensor columns.
fn medians(
    rows: &[LogRow],
    keep: impl Fn(&LogRow) -> bool,
    what: &str,
) -> Result<[f64; 4], String> {
    let used: Vec<&LogRow> = rows
        .iter()
        .filter(|r| r.arrival == "valid" && keep(r))
        .collect();
    if used
        .iter()
        .any(|r| r.foot_raw.iter().any(|x| !x.is_finite()))
    {
        return Err(format!(
            "the {what} log has no foot sensor readings (written before they were logged)"
        ));
    }
    if used.len() < MIN_ROWS {
        return Err(format!(
            "the {what} log has {} valid readings{}, at least {MIN_ROWS} are needed",
            used.len(),
            if what == "standing" { " in stand" } else { "" }
        ));
    }
    Ok(std::array::from_fn(|k| {
        median(used.iter().map(|r| r.foot_raw[k]).collect())
    }))
}

/// The calibration from a hung-up log (all its valid readings: each foot's offset) and a
/// standing log (its valid readings in `stand`, whose loads above the offsets sum to the
/// weight `weight`, N: one scale for the four). The error names the log or the foot that
/// cannot be calibrated.
pub fn foot_force_calibration(
    hung: &[LogRow],
    standing: &[LogRow],
    weight: f64,
) -> Result<FootForceConfig, String> {
    if !(weight.is_finite() && weight > 0.0) {
        return Err(format!("the weight must be positive, got {weight} N"));
    }
    let offset = medians(hung, |_| true, "hung-up")?;
    let loaded = medians(standing, |r| r.mode == Mode::Stand, "standing")?;
    let mut total = 0.0;
    for (k, leg) in ["FR", "FL", "RR", "RL"].iter().enumerate() {
        let load = loaded[k] - offset[k];
        if load < MIN_LOAD_UNITS {
            return Err(format!(
                "foot {leg} reads {:.1} standing and {:.1} hung up: no load on it (is the \
                 hung-up log of the robot in the air, the standing one on the ground?)",
                loaded[k], offset[k]
            ));
        }
        total += load;
    }
    Ok(FootForceConfig {
        scale: [weight / total; 4],
        offset,
    })
}

/// The `[go2.foot_force]` section of a calibration, as TOML text.
pub fn toml_section(c: &FootForceConfig) -> String {
    let list = |v: &[f64; 4]| {
        v.iter()
            .map(|x| format!("{x:.6}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "[go2.foot_force]\nscale = [{}]\noffset = [{}]\n",
        list(&c.scale),
        list(&c.offset)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(mode: Mode, raw: impl Fn(usize) -> [f64; 4], n: usize) -> Vec<LogRow> {
        (0..n)
            .map(|i| LogRow {
                mode,
                arrival: "valid",
                foot_raw: raw(i),
                ..LogRow::default()
            })
            .collect()
    }

    #[test]
    fn known_offsets_and_scales_are_recovered_and_bad_logs_are_named() {
        // sensors of 2 N per unit from 20 (FR), -3 (FL), ...; a 150 N robot standing with
        // 40 % of its weight on the front feet
        let offset = [20.0, -3.0, 100.0, 0.0];
        let share = [0.2, 0.2, 0.3, 0.3];
        let wiggle = |i: usize| [1.0, -1.0, 0.0][i % 3];
        let hung = rows(
            Mode::Passive,
            |i| std::array::from_fn(|k| offset[k] + wiggle(i)),
            300,
        );
        let mut standing = rows(
            Mode::Stand,
            |i| std::array::from_fn(|k| offset[k] + share[k] * 150.0 / 2.0 + wiggle(i)),
            300,
        );
        // rows outside stand (standing up) do not count
        standing.extend(rows(Mode::StandUp, |_| [0.0; 4], 1000));
        let c = foot_force_calibration(&hung, &standing, 150.0).unwrap();
        for k in 0..4 {
            assert!((c.offset[k] - offset[k]).abs() < 1e-9, "{c:?}");
            assert!((c.scale[k] - 2.0).abs() < 1e-9, "{c:?}");
        }
        // round trip through the [go2] file
        let back = crate::Go2Config::parse(&toml_section(&c))
            .unwrap()
            .foot_force;
        for k in 0..4 {
            assert!((back.scale[k] - c.scale[k]).abs() < 1e-6);
        }
        // the logs swapped: no load
        let in_the_air = rows(
            Mode::Stand,
            |i| std::array::from_fn(|k| offset[k] + wiggle(i)),
            300,
        );
        let e = foot_force_calibration(&standing[..300], &in_the_air, 150.0).unwrap_err();
        assert!(e.contains("foot FR") && e.contains("no load"), "{e}");
        let e = foot_force_calibration(&hung[..10], &standing, 150.0).unwrap_err();
        assert!(e.contains("hung-up log has 10 valid readings"), "{e}");
        let e = foot_force_calibration(&hung, &hung, 150.0).unwrap_err();
        assert!(
            e.contains("standing log has 0 valid readings in stand"),
            "{e}"
        );
        let old = rows(Mode::Passive, |_| [f64::NAN; 4], 300);
        let e = foot_force_calibration(&old, &standing, 150.0).unwrap_err();
        assert!(e.contains("no foot sensor readings"), "{e}");
        assert!(foot_force_calibration(&hung, &standing, 0.0).is_err());
    }
}
