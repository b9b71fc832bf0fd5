//! Which samples a shard runs: the K-th of N disjoint parts of the seeded
//! sample set (issue 13, item 5).

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};

/// The K-th of N disjoint parts of a certification's sample set (K counted
/// from 1): the samples whose index `i` has `i mod N = K - 1`.
///
/// Round robin rather than contiguous blocks, because the strata are
/// contiguous index blocks ([`crate::STRATA`]) and their costs differ by two
/// orders of magnitude (the near-singular shells need ~60 times the median
/// trajectory's field evaluations): blocks would hand one shard all of the
/// expensive starts, round robin gives every shard its share of each stratum.
/// Each sample has its own random stream ([`crate::SAMPLING_DESIGN`]), so a
/// sample is the same in a shard as in a single run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(try_from = "ShardFields")]
pub struct Shard {
    /// K, in `1..=count`.
    index: usize,
    /// N, at least 1.
    count: usize,
}

/// The serialised form of a [`Shard`], checked on the way in.
#[derive(Deserialize)]
struct ShardFields {
    index: usize,
    count: usize,
}

impl TryFrom<ShardFields> for Shard {
    type Error = ShardError;
    fn try_from(f: ShardFields) -> Result<Shard, ShardError> {
        Shard::new(f.index, f.count)
    }
}

/// Why a shard specification is invalid.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShardError {
    /// Not of the form `K/N` with K and N whole numbers.
    Syntax(String),
    /// N = 0.
    NoShards,
    /// K is not in `1..=N`.
    IndexOutOfRange {
        /// K.
        index: usize,
        /// N.
        count: usize,
    },
}

impl fmt::Display for ShardError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ShardError::Syntax(t) => write!(
                f,
                "{t:?} is not a shard K/N (K-th of N parts, e.g. 1/4; K and N whole numbers)"
            ),
            ShardError::NoShards => write!(f, "the shard count N must be at least 1"),
            ShardError::IndexOutOfRange { index, count } => write!(
                f,
                "shard {index}/{count}: K must be in 1..={count} (shards are counted from 1)"
            ),
        }
    }
}

impl std::error::Error for ShardError {}

impl Shard {
    /// The whole sample set (1/1): what a single run is.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// The `index`-th of `count` parts.
    ///
    /// # Errors
    /// [`ShardError::NoShards`] for `count = 0`,
    /// [`ShardError::IndexOutOfRange`] unless `1 <= index <= count`.
    pub fn new(index: usize, count: usize) -> Result<Shard, ShardError> {
        if count == 0 {
            return Err(ShardError::NoShards);
        }
        if !(1..=count).contains(&index) {
            return Err(ShardError::IndexOutOfRange { index, count });
        }
        Ok(Shard { index, count })
    }

    /// K (from 1).
    #[must_use]
    pub fn index(self) -> usize {
        self.index
    }

    /// N.
    #[must_use]
    pub fn count(self) -> usize {
        self.count
    }

    /// Whether sample `i` belongs to this shard.
    #[must_use]
    pub fn contains(self, i: usize) -> bool {
        i % self.count == self.index - 1
    }

    /// The indices of this shard's samples out of `samples`, increasing.
    pub fn indices(self, samples: usize) -> impl Iterator<Item = usize> {
        (self.index - 1..samples).step_by(self.count)
    }

    /// How many of `samples` this shard runs.
    #[must_use]
    pub fn len(self, samples: usize) -> usize {
        samples.saturating_sub(self.index - 1).div_ceil(self.count)
    }

    /// File name of its partial result: `shard-K-of-N.cbor`.
    #[must_use]
    pub fn file_name(self) -> String {
        format!("shard-{}-of-{}.cbor", self.index, self.count)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = ShardError;
    /// Parses `K/N` (surrounding spaces allowed).
    fn from_str(text: &str) -> Result<Shard, ShardError> {
        let syntax = || ShardError::Syntax(text.to_owned());
        let (k, n) = text.trim().split_once('/').ok_or_else(syntax)?;
        let whole = |t: &str| -> Result<usize, ShardError> {
            let t = t.trim();
            if t.is_empty() || !t.bytes().all(|b| b.is_ascii_digit()) {
                return Err(syntax());
            }
            t.parse().map_err(|_| syntax())
        };
        Shard::new(whole(k)?, whole(n)?)
    }
}

#[cfg(test)]
mod tests {
    use super::{Shard, ShardError};

    #[test]
    fn parses_k_of_n_and_refuses_the_rest() {
        assert_eq!("2/4".parse::<Shard>().unwrap(), Shard::new(2, 4).unwrap());
        assert_eq!(" 1 / 1 ".parse::<Shard>().unwrap(), Shard::WHOLE);
        assert_eq!(
            "0/4".parse::<Shard>(),
            Err(ShardError::IndexOutOfRange { index: 0, count: 4 })
        );
        assert_eq!(
            "5/4".parse::<Shard>(),
            Err(ShardError::IndexOutOfRange { index: 5, count: 4 })
        );
        assert_eq!("1/0".parse::<Shard>(), Err(ShardError::NoShards));
        for bad in [
            "", "garbage", "1", "1/", "/4", "1/4/2", "-1/4", "+1/4", "1.5/4", "a/b",
        ] {
            assert!(
                matches!(bad.parse::<Shard>(), Err(ShardError::Syntax(_))),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn shards_partition_the_samples() {
        for n in [0usize, 1, 7, 400, 401] {
            for count in [1usize, 2, 3, 4, 9] {
                let mut seen = vec![0u8; n];
                for k in 1..=count {
                    let s = Shard::new(k, count).unwrap();
                    let idx: Vec<usize> = s.indices(n).collect();
                    assert_eq!(idx.len(), s.len(n), "{s} of {n}");
                    for i in idx {
                        assert!(s.contains(i));
                        seen[i] += 1;
                    }
                }
                assert!(seen.iter().all(|&c| c == 1), "n = {n}, N = {count}");
            }
        }
    }

    #[test]
    fn deserialising_checks_the_range() {
        let ok: Shard = serde_json::from_str(r#"{"index":3,"count":4}"#).unwrap();
        assert_eq!(ok, Shard::new(3, 4).unwrap());
        assert!(serde_json::from_str::<Shard>(r#"{"index":0,"count":4}"#).is_err());
        assert!(serde_json::from_str::<Shard>(r#"{"index":1,"count":0}"#).is_err());
    }
}
