//! Grid presets and direction sets of an evaluation: the paper grid, the quick grid, the
//! angular grids of a rotational kick.

use super::*;

/// The grid preset `name` (`paper` or `quick`), with `episodes` per cell if given and without
/// the c50 extension if `no_extension`.
pub fn grid_preset(
    name: &str,
    episodes: Option<u32>,
    no_extension: bool,
) -> Result<GridSpec, EvalError> {
    let mut grid = match name {
        "paper" => GridSpec::paper(),
        "quick" => GridSpec::quick(),
        other => {
            return Err(EvalError::setting(
                "grid",
                format!("must be 'paper' or 'quick', got '{other}'"),
            ))
        }
    };
    if let Some(n) = episodes {
        if n == 0 {
            return Err(EvalError::setting("episodes", "must be at least 1"));
        }
        grid.episodes_per_cell = n;
    }
    if no_extension {
        grid.extension = None;
    }
    Ok(grid)
}

/// The grid of `name` (`paper` or `quick`) for disturbance `mode` and the direction set
/// `directions` (`--directions`: `cardinal`, `horizontal:N` or `x,y,z;…`; `None`: cardinal):
/// the paper's magnitudes for a push or force pulse, [`GridSpec::angular`] /
/// [`GridSpec::angular_quick`] for a rotational kick.
pub fn grid_for(
    name: &str,
    episodes: Option<u32>,
    no_extension: bool,
    mode: DisturbanceMode,
    directions: Option<&str>,
) -> Result<GridSpec, EvalError> {
    let mut grid = grid_preset(name, episodes, no_extension)?;
    if mode == DisturbanceMode::AngularJump {
        let mut angular = if name == "quick" {
            GridSpec::angular_quick()
        } else {
            GridSpec::angular()
        };
        angular.episodes_per_cell = grid.episodes_per_cell;
        if no_extension {
            angular.extension = None;
        }
        grid = angular;
    }
    if let Some(spec) = directions {
        grid.directions = crate::grid::parse_directions(spec, direction_kind(mode))?;
    }
    Ok(grid)
}

/// What the disturbance vector of `mode` changes: linear velocity, or angular for a kick.
pub fn direction_kind(mode: DisturbanceMode) -> DirectionKind {
    match mode {
        DisturbanceMode::AngularJump => DirectionKind::Angular,
        DisturbanceMode::VelocityJump | DisturbanceMode::ForcePulse => DirectionKind::Linear,
    }
}
