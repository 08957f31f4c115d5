//! [`Shard`]: one share of a grid's episodes, for running it on several processes or machines.

use crate::EvalError;

/// One share of a grid for running it on several processes or machines: shard `index` of
/// `count` runs, in every cell it needs, the episodes whose index ≡ `index` (mod `count`), so
/// each shard simulates the pre-disturbance prefix of its episode seeds once for all cells.
/// Shares are stored per cell and merged into the ordinary cell cache once all `count` exist.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Shard {
    /// This shard, 0-based (K of "K/N").
    pub index: u32,
    /// Number of shards (N of "K/N").
    pub count: u32,
}

impl Shard {
    /// Shard `index` of `count`; refuses `count = 0` and `index ≥ count`.
    pub fn new(index: u32, count: u32) -> Result<Self, EvalError> {
        if count == 0 {
            return Err(EvalError::InvalidArgument {
                name: "shard",
                reason: "the shard count N of K/N must be at least 1".into(),
            });
        }
        if index >= count {
            return Err(EvalError::InvalidArgument {
                name: "shard",
                reason: format!(
                    "shard index {index} is not below the count {count} (K/N takes K = 0 … N−1)"
                ),
            });
        }
        Ok(Shard { index, count })
    }

    /// Whether episode `episode` of every cell belongs to this shard.
    pub fn owns(&self, episode: u32) -> bool {
        episode % self.count == self.index
    }

    /// Number of this shard's episodes in a cell of `episodes`.
    pub fn share(&self, episodes: u32) -> u32 {
        (0..episodes).filter(|&e| self.owns(e)).count() as u32
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl std::str::FromStr for Shard {
    type Err = EvalError;
    /// Parses "K/N" (e.g. "0/4").
    fn from_str(s: &str) -> Result<Self, EvalError> {
        let bad = || EvalError::InvalidArgument {
            name: "shard",
            reason: format!("expected K/N with 0 ≤ K < N (e.g. 0/4), got '{s}'"),
        };
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let k: u32 = k.trim().parse().map_err(|_| bad())?;
        let n: u32 = n.trim().parse().map_err(|_| bad())?;
        Shard::new(k, n)
    }
}
