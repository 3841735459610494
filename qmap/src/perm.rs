//! Permutation tables: how the other orderings of the same three landmarks relate to
//! AB:C.
//!
//! For landmarks A, B, C the six orderings are AB:C, BA:C, AC:B, CA:B, BC:A, CB:A.
//! Swapping the baseline (BA:C) is exact: `s → 21 − s`. The others depend on where C
//! lies inside its state, so they are conditional tables `W[i][s] = P(perm = s | AB:C = i)`
//! with C uniform in state `i` ∩ box (A = (0,0), B = (0,1)), estimated by sampling like
//! the composition table (mirror symmetry `W[m(i)][m(s)] = W[i][s]` enforced by pooling).
//! AC:B and BC:A are sampled; CA:B and CB:A follow exactly from them by the swap
//! (`W_CA:B[i][s] = W_AC:B[i][21−s]`). Each table is also a pairwise [`Potential`] over
//! (AB:C, permuted triplet) for the triplet graph's optional permutation links.

use std::sync::{Arc, OnceLock};

use serde::{Deserialize, Serialize};

use crate::compose::{DEFAULT_BOX, TableParams, sample_counts};
use crate::dist::Dist;
use crate::edc::{NUM_STATES, State, classify};
use crate::error::QmapError;
use crate::propagate::Potential;

const N: usize = NUM_STATES;

/// One of the five other orderings of a triplet AB:C.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Perm {
    /// BA:C — baseline swapped (exact: s → 21 − s).
    BaC,
    /// AC:B — B in the frame A→C.
    AcB,
    /// CA:B — B in the frame C→A.
    CaB,
    /// BC:A — A in the frame B→C.
    BcA,
    /// CB:A — A in the frame C→B.
    CbA,
}

impl Perm {
    /// All five, in a fixed order.
    pub const ALL: [Perm; 5] = [Perm::BaC, Perm::AcB, Perm::CaB, Perm::BcA, Perm::CbA];

    /// The permuted triplet id: `[a, b, c]` ↦ e.g. `[a, c, b]` for AC:B. `O(1)`.
    pub fn apply(self, [a, b, c]: [u32; 3]) -> [u32; 3] {
        match self {
            Perm::BaC => [b, a, c],
            Perm::AcB => [a, c, b],
            Perm::CaB => [c, a, b],
            Perm::BcA => [b, c, a],
            Perm::CbA => [c, b, a],
        }
    }

    /// The permutation undoing this one (`p.inverse().apply(p.apply(id)) == id`).
    pub fn inverse(self) -> Perm {
        match self {
            Perm::CaB => Perm::BcA,
            Perm::BcA => Perm::CaB,
            p => p,
        }
    }

    /// Whether the state map is exact (only BA:C).
    pub fn is_exact(self) -> bool {
        self == Perm::BaC
    }

    fn index(self) -> usize {
        Perm::ALL.iter().position(|&p| p == self).unwrap_or(0)
    }
}

/// A conditional table `W[i][s] = P(perm = s | AB:C = i)`.
#[derive(Debug, Clone)]
pub struct PermTable {
    perm: Perm,
    w: Vec<f64>,
    potential: Arc<Potential>,
}

impl PermTable {
    fn from_rows(perm: Perm, w: Vec<f64>) -> Result<Self, QmapError> {
        let potential = Arc::new(Potential::new(N, 2, w.clone())?);
        Ok(PermTable { perm, w, potential })
    }

    /// Which ordering this table maps to.
    pub fn perm(&self) -> Perm {
        self.perm
    }

    /// `P(perm = s | AB:C = i)` for 0-based indices (0 out of range).
    pub fn get(&self, i: usize, s: usize) -> f64 {
        if i < N && s < N {
            self.w[i * N + s]
        } else {
            0.0
        }
    }

    /// Row-major `W[i][s]`.
    pub fn dense(&self) -> &[f64] {
        &self.w
    }

    /// Forward: the distribution of the permuted triplet given AB:C ~ `p`:
    /// `q[s] = Σ_i p[i]·W[i][s]`. `O(400)`.
    pub fn forward(&self, p: &Dist) -> Dist {
        let mut q = [0.0; N];
        for (i, &pi) in p.probs().iter().enumerate() {
            if pi != 0.0 {
                for (s, qs) in q.iter_mut().enumerate() {
                    *qs += pi * self.w[i * N + s];
                }
            }
        }
        Dist::from_weights(&q).unwrap_or_default()
    }

    /// Backward: AB:C from an estimate `q` of the permuted triplet, taking AB:C's states
    /// a priori equally likely: `p[i] ∝ Σ_s W[i][s]·q[s]`. `O(400)`.
    pub fn backward(&self, q: &Dist) -> Dist {
        let mut p = [0.0; N];
        for (i, pi) in p.iter_mut().enumerate() {
            *pi = (0..N).map(|s| self.w[i * N + s] * q.probs()[s]).sum();
        }
        Dist::from_weights(&p).unwrap_or_default()
    }

    /// The table as a pairwise [`Potential`] over (AB:C, permuted triplet).
    pub fn potential(&self) -> Arc<Potential> {
        Arc::clone(&self.potential)
    }
}

/// The five permutation tables.
#[derive(Debug, Clone)]
pub struct PermTables {
    tables: Vec<PermTable>,
    samples: u32,
    seed: u64,
    bbox: [f64; 4],
    raw_ac: Vec<u32>,
    raw_bc: Vec<u32>,
}

const MAGIC: &[u8; 8] = b"QMPT0001";

fn swap_idx(s: usize) -> usize {
    N - 1 - s
}

fn mirror_idx(i: usize) -> usize {
    State::from_index(i)
        .map(|s| s.mirror().index())
        .unwrap_or(i)
}

impl PermTables {
    /// Estimate the tables with `params.samples` points per AB:C state (see module docs).
    /// Cost `O(40 · samples)` classifications over the rayon pool.
    pub fn generate(params: &TableParams) -> Result<Self, QmapError> {
        let a = [0.0, 0.0];
        let b = [0.0, 1.0];
        let ac = sample_counts(params, 1, 0xAC, |_, c, _| classify(a, c, b).ok())?;
        let bc = sample_counts(params, 1, 0xBC, |_, c, _| classify(b, c, a).ok())?;
        Self::from_counts(params.samples, params.seed, params.bbox, ac, bc)
    }

    /// The compact binary form (raw per-state counts of AC:B and BC:A, little-endian).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut b = Vec::new();
        b.extend_from_slice(MAGIC);
        b.extend_from_slice(&self.samples.to_le_bytes());
        b.extend_from_slice(&self.seed.to_le_bytes());
        for v in self.bbox {
            b.extend_from_slice(&v.to_le_bytes());
        }
        for c in self.raw_ac.iter().chain(&self.raw_bc) {
            b.extend_from_slice(&c.to_le_bytes());
        }
        b
    }

    /// Decode [`PermTables::to_bytes`]. `O(800)`.
    pub fn from_bytes(b: &[u8]) -> Result<Self, QmapError> {
        let want = 8 + 4 + 8 + 32 + 2 * N * N * 4;
        if b.len() != want || &b[..8] != MAGIC {
            return Err(QmapError::Table(format!(
                "cannot decode permutation tables: expected {want} bytes with magic QMPT0001"
            )));
        }
        let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
        let u64_at = |o: usize| {
            let mut s = [0u8; 8];
            s.copy_from_slice(&b[o..o + 8]);
            u64::from_le_bytes(s)
        };
        let samples = u32_at(8);
        let seed = u64_at(12);
        let mut bbox = [0.0; 4];
        for (q, v) in bbox.iter_mut().enumerate() {
            *v = f64::from_bits(u64_at(20 + 8 * q));
        }
        let counts: Vec<u32> = (0..2 * N * N).map(|q| u32_at(52 + 4 * q)).collect();
        Self::from_counts(
            samples,
            seed,
            bbox,
            counts[..N * N].to_vec(),
            counts[N * N..].to_vec(),
        )
    }

    fn from_counts(
        samples: u32,
        seed: u64,
        bbox: [f64; 4],
        ac: Vec<u32>,
        bc: Vec<u32>,
    ) -> Result<Self, QmapError> {
        let mirror = bbox[0] == -bbox[1];
        let rows = |raw: &[u32]| -> Result<Vec<f64>, QmapError> {
            let mut w = vec![0.0; N * N];
            for i in 0..N {
                let mut row = [0u64; N];
                for s in 0..N {
                    row[s] = raw[i * N + s] as u64;
                    if mirror {
                        row[s] += raw[mirror_idx(i) * N + mirror_idx(s)] as u64;
                    }
                }
                let total: u64 = row.iter().sum();
                if total == 0 {
                    return Err(QmapError::Table(format!(
                        "permutation table row {} has no samples",
                        i + 1
                    )));
                }
                for s in 0..N {
                    w[i * N + s] = row[s] as f64 / total as f64;
                }
            }
            Ok(w)
        };
        let w_ac = rows(&ac)?;
        let w_bc = rows(&bc)?;
        let swapped = |w: &[f64]| -> Vec<f64> {
            let mut o = vec![0.0; N * N];
            for i in 0..N {
                for s in 0..N {
                    o[i * N + s] = w[i * N + swap_idx(s)];
                }
            }
            o
        };
        let mut w_ba = vec![0.0; N * N];
        for i in 0..N {
            w_ba[i * N + swap_idx(i)] = 1.0;
        }
        let tables = vec![
            PermTable::from_rows(Perm::BaC, w_ba)?,
            PermTable::from_rows(Perm::AcB, w_ac.clone())?,
            PermTable::from_rows(Perm::CaB, swapped(&w_ac))?,
            PermTable::from_rows(Perm::BcA, w_bc.clone())?,
            PermTable::from_rows(Perm::CbA, swapped(&w_bc))?,
        ];
        Ok(PermTables {
            tables,
            samples,
            seed,
            bbox,
            raw_ac: ac,
            raw_bc: bc,
        })
    }

    /// The table of one ordering.
    pub fn get(&self, p: Perm) -> &PermTable {
        &self.tables[p.index()]
    }

    /// Samples per AB:C state used.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Seed used.
    pub fn seed(&self) -> u64 {
        self.seed
    }
}

static DEFAULT_BYTES: &[u8] = include_bytes!("../data/perm_tables.bin");

/// The default permutation tables, decoded on first use from `data/perm_tables.bin`
/// (generated with 2 000 000 samples per state, seed 1, the default box; regenerate with
/// [`PermTables::generate`] and [`PermTables::to_bytes`]). Should the shipped bytes ever
/// fail to decode (the tests check they do not), they are regenerated with 200 000
/// samples per state.
pub fn default_perm_tables() -> &'static PermTables {
    static T: OnceLock<PermTables> = OnceLock::new();
    T.get_or_init(|| {
        PermTables::from_bytes(DEFAULT_BYTES).unwrap_or_else(|_| {
            PermTables::generate(&TableParams {
                samples: 200_000,
                seed: 1,
                bbox: DEFAULT_BOX,
            })
            .unwrap_or_else(|e| unreachable!("default permutation parameters are valid: {e}"))
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> PermTables {
        PermTables::generate(&TableParams {
            samples: 3000,
            seed: 9,
            bbox: DEFAULT_BOX,
        })
        .unwrap()
    }

    #[test]
    fn shipped_tables_decode_and_round_trip() {
        let t = PermTables::from_bytes(DEFAULT_BYTES).unwrap();
        let again = PermTables::from_bytes(&t.to_bytes()).unwrap();
        for p in Perm::ALL {
            assert_eq!(t.get(p).dense(), again.get(p).dense());
        }
        assert_eq!(t.samples(), 2_000_000);
    }

    #[test]
    fn ids_and_inverses() {
        let id = [1, 2, 3];
        for p in Perm::ALL {
            assert_eq!(p.inverse().apply(p.apply(id)), id, "{p:?}");
            assert_ne!(p.apply(id), id);
        }
        for p in [Perm::BaC, Perm::AcB, Perm::CbA] {
            assert_eq!(p.apply(p.apply(id)), id, "{p:?} is an involution on ids");
        }
    }

    #[test]
    fn tables_are_stochastic_and_mirror_symmetric() {
        let t = small();
        for p in Perm::ALL {
            let w = t.get(p);
            for i in 0..N {
                let s: f64 = (0..N).map(|s| w.get(i, s)).sum();
                assert!((s - 1.0).abs() < 1e-12);
                for s in 0..N {
                    assert!((w.get(i, s) - w.get(mirror_idx(i), mirror_idx(s))).abs() < 1e-12);
                }
            }
        }
        // BA:C is the exact involution s -> 21 - s
        let ba = t.get(Perm::BaC);
        for i in 0..N {
            let d = Dist::one_hot(State::from_index(i).unwrap());
            assert_eq!(ba.forward(&ba.forward(&d)), d);
        }
        // CA:B is AC:B followed by the exact swap
        for i in 0..N {
            for s in 0..N {
                assert_eq!(
                    t.get(Perm::CaB).get(i, s),
                    t.get(Perm::AcB).get(i, swap_idx(s))
                );
                assert_eq!(
                    t.get(Perm::CbA).get(i, s),
                    t.get(Perm::BcA).get(i, swap_idx(s))
                );
            }
        }
    }
}
