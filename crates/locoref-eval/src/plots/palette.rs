//! One colour per controller kind, the same in every figure: the table [`KIND_COLOURS`], the
//! kind read from a series' name ([`SeriesKind::of_name`]), and a series' colour in a figure
//! ([`series_colours`]): the kind's colour, a shade of it for the second and later series of
//! the same kind, and for names of no known kind colours that no kind uses.

use locoref_env::config::ActionGroup;
use plotters::style::RGBColor;

/// What a drawn series (a result set, a training run) is, for its colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SeriesKind {
    /// The proposed controller (policy seeds, the unablated reference).
    Proposed,
    /// The model-based backbone alone (zero action).
    Backbone,
    /// The MPC+WBIC baseline.
    Mpc,
    /// The joint-space RL baseline.
    JointSpace,
    /// A training-time channel ablation arm: the proposed controller without one action group.
    Ablation(ActionGroup),
    /// None of the above (its colours come from [`OTHER_COLOURS`]).
    Other,
}

/// The kinds' colours (sRGB), the one table every figure takes a controller's colour from.
pub const KIND_COLOURS: [(SeriesKind, [u8; 3]); 9] = [
    (SeriesKind::Proposed, [31, 119, 180]),
    (SeriesKind::Backbone, [44, 160, 44]),
    (SeriesKind::Mpc, [255, 127, 14]),
    (SeriesKind::JointSpace, [148, 103, 189]),
    (SeriesKind::Ablation(ActionGroup::Foothold), [214, 39, 40]),
    (
        SeriesKind::Ablation(ActionGroup::BodyVelocity),
        [140, 86, 75],
    ),
    (SeriesKind::Ablation(ActionGroup::Force), [227, 119, 194]),
    (SeriesKind::Ablation(ActionGroup::Cadence), [23, 190, 207]),
    (SeriesKind::Ablation(ActionGroup::Height), [188, 189, 34]),
];

/// Colours of series of no known kind, in order of appearance (none of them a kind's, none a
/// grey that anti-aliased text could make).
pub const OTHER_COLOURS: [[u8; 3]; 6] = [
    [57, 59, 121],
    [140, 109, 49],
    [99, 121, 57],
    [173, 73, 74],
    [123, 65, 115],
    [82, 84, 163],
];

/// The ablation arms in the paper's order of Fig. 5 (largest grid-survival loss first), with
/// the words that name them in set and folder names.
pub const ARM_WORDS: [(ActionGroup, &[&str]); 5] = [
    (ActionGroup::Foothold, &["foothold"]),
    (ActionGroup::BodyVelocity, &["body-velocity", "body-vel"]),
    (ActionGroup::Force, &["force", "grf"]),
    (ActionGroup::Cadence, &["cadence"]),
    (ActionGroup::Height, &["height"]),
];

/// Prefixes that mark a name as an ablation arm ("no-foothold", "ablate-force", "fixed-grf").
const ARM_PREFIXES: [&str; 4] = ["no-", "ablate-", "ablated-", "fixed-"];

impl SeriesKind {
    /// The kind a set or run name denotes, case and `_`/space/`-` insensitive: `backbone`,
    /// `mpc…`, `joint…`, an arm (`no-<arm>`, `ablate-<arm>`, `fixed-<arm>`; arms `foothold`,
    /// `body-velocity`, `force`/`grf`, `cadence`, `height`), then `proposed…`, `unablated`,
    /// `policy`, `seed<k>` as the proposed controller, else [`SeriesKind::Other`]. A bare
    /// arm word counts only after those (so "proposed-s0-force-pulse" is the proposed one).
    pub fn of_name(name: &str) -> SeriesKind {
        let n: String = name
            .to_ascii_lowercase()
            .chars()
            .map(|c| if c == '_' || c == ' ' { '-' } else { c })
            .collect();
        if n.contains("backbone") {
            return SeriesKind::Backbone;
        }
        if n.contains("mpc") {
            return SeriesKind::Mpc;
        }
        if n.contains("joint") {
            return SeriesKind::JointSpace;
        }
        let arm_word = |prefixed: bool| {
            ARM_WORDS.iter().find_map(|(g, words)| {
                words
                    .iter()
                    .any(|w| {
                        if prefixed {
                            ARM_PREFIXES.iter().any(|p| n.contains(&format!("{p}{w}")))
                        } else {
                            n.contains(w)
                        }
                    })
                    .then_some(SeriesKind::Ablation(*g))
            })
        };
        if let Some(k) = arm_word(true) {
            return k;
        }
        if ["proposed", "unablated", "policy", "seed"]
            .iter()
            .any(|w| n.contains(w))
            || n.strip_prefix('s')
                .is_some_and(|d| !d.is_empty() && d.chars().all(|c| c.is_ascii_digit()))
        {
            return SeriesKind::Proposed;
        }
        arm_word(false).unwrap_or(SeriesKind::Other)
    }

    /// The kind's colour from [`KIND_COLOURS`] (`None` for [`SeriesKind::Other`]).
    pub fn colour(self) -> Option<[u8; 3]> {
        KIND_COLOURS
            .iter()
            .find(|(k, _)| *k == self)
            .map(|(_, c)| *c)
    }
}

/// The `k`-th shade of a kind's colour: the colour itself, then alternately darker and
/// lighter, so that several series of one kind (seeds, variants) stay apart.
fn shade([r, g, b]: [u8; 3], k: usize) -> [u8; 3] {
    if k == 0 {
        return [r, g, b];
    }
    let step = k.div_ceil(2) as f64;
    // far enough apart to tell three lines of one kind apart at a glance
    let amount = (0.45 * step).min(0.8);
    let target = if k % 2 == 1 { 0.0 } else { 255.0 };
    let mix = |c: u8| (c as f64 + (target - c as f64) * amount).round() as u8;
    [mix(r), mix(g), mix(b)]
}

/// Each series' colour, given the series' names in drawing order: its kind's colour for the
/// first of a kind, shades of it for later ones, and [`OTHER_COLOURS`] in turn for names of
/// no known kind. A kind keeps its colour whatever else the figure draws.
pub fn series_colours<S: AsRef<str>>(names: &[S]) -> Vec<[u8; 3]> {
    let mut seen: Vec<(SeriesKind, usize)> = Vec::new();
    let mut others = 0usize;
    names
        .iter()
        .map(|name| {
            let kind = SeriesKind::of_name(name.as_ref());
            match kind.colour() {
                None => {
                    let c = OTHER_COLOURS[others % OTHER_COLOURS.len()];
                    let round = others / OTHER_COLOURS.len();
                    others += 1;
                    shade(c, round)
                }
                Some(c) => {
                    let k = match seen.iter_mut().find(|(s, _)| *s == kind) {
                        Some((_, count)) => {
                            *count += 1;
                            *count - 1
                        }
                        None => {
                            seen.push((kind, 1));
                            0
                        }
                    };
                    shade(c, k)
                }
            }
        })
        .collect()
}

/// [`series_colours`] as plotters colours.
pub(super) fn series_rgb<S: AsRef<str>>(names: &[S]) -> Vec<RGBColor> {
    series_colours(names)
        .into_iter()
        .map(|[r, g, b]| RGBColor(r, g, b))
        .collect()
}

/// Colours of the directions in figures that draw one line per push direction (not a
/// controller's colour: these figures draw one controller).
pub(super) fn direction_colour(i: usize) -> RGBColor {
    const DIRECTIONS: [RGBColor; 8] = [
        RGBColor(0, 0, 0),
        RGBColor(230, 159, 0),
        RGBColor(86, 180, 233),
        RGBColor(0, 158, 115),
        RGBColor(213, 94, 0),
        RGBColor(204, 121, 167),
        RGBColor(0, 114, 178),
        RGBColor(240, 228, 66),
    ];
    DIRECTIONS[i % DIRECTIONS.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_of_the_plan_have_their_kinds() {
        use SeriesKind::*;
        for (name, kind) in [
            ("backbone", Backbone),
            ("mpc_wbic", Mpc),
            ("MPC+WBIC", Mpc),
            ("joint_rl", JointSpace),
            ("joint-rl-s1", JointSpace),
            ("proposed", Proposed),
            ("proposed-s0", Proposed),
            ("proposed-s0-force-pulse", Proposed),
            ("unablated", Proposed),
            ("seed3", Proposed),
            ("s2", Proposed),
            ("no-foothold", Ablation(ActionGroup::Foothold)),
            ("ablate-foothold", Ablation(ActionGroup::Foothold)),
            ("no-body-velocity", Ablation(ActionGroup::BodyVelocity)),
            ("ablate-body_velocity", Ablation(ActionGroup::BodyVelocity)),
            ("no-force", Ablation(ActionGroup::Force)),
            ("Fixed GRF", Ablation(ActionGroup::Force)),
            ("no-height", Ablation(ActionGroup::Height)),
            ("Fixed cadence", Ablation(ActionGroup::Cadence)),
            ("recipe-b", Other),
        ] {
            assert_eq!(SeriesKind::of_name(name), kind, "{name}");
        }
    }

    #[test]
    fn a_kind_keeps_its_colour_whatever_else_is_drawn() {
        let a = series_colours(&["proposed", "backbone", "mpc_wbic"]);
        let b = series_colours(&["backbone", "joint_rl"]);
        assert_eq!(a[1], b[0]);
        assert_eq!(a[1], SeriesKind::Backbone.colour().unwrap());
        // every kind its own colour, none of them an "other" colour
        for (i, (_, c)) in KIND_COLOURS.iter().enumerate() {
            assert!(KIND_COLOURS[..i].iter().all(|(_, d)| d != c));
            assert!(!OTHER_COLOURS.contains(c));
        }
    }

    #[test]
    fn series_of_one_kind_get_distinct_shades() {
        let c = series_colours(&["proposed-s0", "proposed-s1", "proposed-s2", "x", "y"]);
        assert_eq!(c[0], SeriesKind::Proposed.colour().unwrap());
        for i in 0..c.len() {
            for j in 0..i {
                assert_ne!(c[i], c[j], "series {i} and {j}");
            }
        }
        assert_eq!(&c[3..], &OTHER_COLOURS[..2]);
    }
}
