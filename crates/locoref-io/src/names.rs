//! File-safe names: a user's or a plan's name (an instance, a controller) made usable as part
//! of a file name.

/// `name` with every character other than ASCII letters, digits and those in `keep` replaced
/// by `_` (so `_` always survives).
pub fn sanitize_name(name: &str, keep: &[char]) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || keep.contains(&c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_letters_digits_and_the_kept_characters_survive() {
        assert_eq!(
            sanitize_name("policy:runs/a b.s0", &['-', '_']),
            "policy_runs_a_b_s0"
        );
        assert_eq!(
            sanitize_name("seed-7_x.v2", &['.', '-', '_']),
            "seed-7_x.v2"
        );
        assert_eq!(sanitize_name("é/ü", &[]), "___");
    }
}
