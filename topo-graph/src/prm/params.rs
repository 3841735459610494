//! Parameters of the roadmap: size, connection rule, lazy checking and smoothing.

use serde::{Deserialize, Serialize};

use crate::error::TopoError;

/// How new roadmap nodes are connected to their neighbours. As JSON:
/// `{"rule": "k_nearest", "k": 10}`, `{"rule": "k_prm_star"}`, `{"rule": "radius_prm_star"}`;
/// any other key is refused (serde's internally tagged unit variants would ignore it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
#[non_exhaustive]
pub enum Connection {
    /// A fixed number of nearest neighbours.
    KNearest {
        /// Number of neighbours.
        k: usize,
    },
    /// PRM*'s `k(n) = ⌈e·(1 + 1/d)·ln n⌉`, `d = 2`.
    KPrmStar,
    /// PRM*'s radius `r(n) = γ (ln n / n)^{1/2}`.
    RadiusPrmStar,
}

impl<'de> Deserialize<'de> for Connection {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        #[derive(Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Doc {
            rule: String,
            k: Option<usize>,
        }
        const RULES: &[&str] = &["k_nearest", "k_prm_star", "radius_prm_star"];
        let doc = Doc::deserialize(d)?;
        match (doc.rule.as_str(), doc.k) {
            ("k_nearest", Some(k)) => Ok(Connection::KNearest { k }),
            ("k_nearest", None) => Err(D::Error::missing_field("k")),
            ("k_prm_star", None) => Ok(Connection::KPrmStar),
            ("radius_prm_star", None) => Ok(Connection::RadiusPrmStar),
            ("k_prm_star" | "radius_prm_star", Some(_)) => {
                Err(D::Error::unknown_field("k", &["rule"]))
            }
            (other, _) => Err(D::Error::unknown_variant(other, RULES)),
        }
    }
}

/// Parameters of the roadmap and of its queries.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrmParams {
    /// Number of valid samples in the roadmap.
    pub samples: usize,
    /// Neighbour rule.
    pub connection: Connection,
    /// Check edges lazily (only those on candidate paths).
    pub lazy: bool,
    /// Seed of the sampler and of the shortcutting.
    pub seed: u64,
    /// Nearest roadmap nodes tried when joining a start or goal to the roadmap.
    pub join_candidates: usize,
    /// Random partial-shortcut attempts per smoothing round.
    pub shortcut_attempts: usize,
    /// Smoothing rounds at most (each: line of sight, partial shortcuts, corner pulling).
    pub smoothing_rounds: usize,
    /// Sampling attempts per wanted sample before giving up (a mostly blocked region).
    pub attempts_per_sample: usize,
    /// Fraction of sampling attempts that use the bridge test (two nearby configurations
    /// in collision, their free midpoint kept) to put nodes into narrow passages.
    pub bridge_fraction: f64,
    /// Standard deviation (metres) of the bridge test's second configuration.
    pub bridge_sigma: f64,
    /// When a query finds no path, grow the roadmap by `samples` more nodes and retry, at
    /// most this many times, before reporting [`TopoError::NoPath`]. The roadmap never
    /// grows past `samples · (growth_rounds + 1)` nodes this way.
    pub growth_rounds: usize,
}

impl Default for PrmParams {
    fn default() -> Self {
        PrmParams {
            samples: 400,
            connection: Connection::KPrmStar,
            lazy: true,
            seed: 0,
            join_candidates: 24,
            shortcut_attempts: 40,
            smoothing_rounds: 6,
            attempts_per_sample: 30,
            bridge_fraction: 0.3,
            bridge_sigma: 0.5,
            growth_rounds: 3,
        }
    }
}

impl PrmParams {
    /// Check every field's range ([`Prm::build`](super::Prm::build) calls this). Ranges: `samples` in
    /// 1..=1 000 000; `join_candidates` in 1..=10 000; `shortcut_attempts` ≤ 1 000 000;
    /// `smoothing_rounds` ≤ 1000; `attempts_per_sample` in 1..=100 000; `bridge_fraction`
    /// in [0, 1]; `bridge_sigma` finite and > 0; `growth_rounds` ≤ 100; `connection.k` (for
    /// [`Connection::KNearest`]) in 1..=10 000. O(1).
    ///
    /// # Errors
    /// [`TopoError::InvalidParam`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), TopoError> {
        let counts = [
            ("samples", self.samples, 1, 1_000_000),
            ("join_candidates", self.join_candidates, 1, 10_000),
            ("shortcut_attempts", self.shortcut_attempts, 0, 1_000_000),
            ("smoothing_rounds", self.smoothing_rounds, 0, 1000),
            ("attempts_per_sample", self.attempts_per_sample, 1, 100_000),
            ("growth_rounds", self.growth_rounds, 0, 100),
        ];
        for (name, v, lo, hi) in counts {
            if !(lo..=hi).contains(&v) {
                return Err(TopoError::param(name, format!("{v} is not in {lo}..={hi}")));
            }
        }
        if !(0.0..=1.0).contains(&self.bridge_fraction) {
            return Err(TopoError::param("bridge_fraction", "must be in [0, 1]"));
        }
        if !(self.bridge_sigma.is_finite() && self.bridge_sigma > 0.0) {
            return Err(TopoError::param("bridge_sigma", "must be positive"));
        }
        if let Connection::KNearest { k } = self.connection
            && !(1..=10_000).contains(&k)
        {
            return Err(TopoError::param(
                "connection.k",
                format!("{k} is not in 1..=10000"),
            ));
        }
        Ok(())
    }
}
