//! The planner's triplet record: for every canonical triplet the camera positions it was
//! seen from together and the host's present ISC.

use crate::error::PlannerError;
use crate::geom::dist;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Canonical triplet id `[a, b, c]` with a < b < c (AB:C).
pub type TripletKey = [u32; 3];

/// Sort three ids into a canonical key (`None` if two are equal).
pub fn canonical(a: u32, b: u32, c: u32) -> Option<TripletKey> {
    let mut k = [a, b, c];
    k.sort_unstable();
    (k[0] != k[1] && k[1] != k[2]).then_some(k)
}

/// What the planner knows about one triplet.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TripletRecord {
    /// Camera positions of the views that saw all three landmarks.
    pub views: Vec<[f64; 2]>,
    /// Present ISC from the qualitative map (host-supplied), if any.
    pub isc: Option<f64>,
}

/// The planner's triplet bookkeeping (deterministic order).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TripletMap {
    /// Records by canonical key.
    pub records: BTreeMap<TripletKey, TripletRecord>,
    /// Minimum spacing between two recorded views of a triplet (m).
    pub min_view_spacing: f64,
}

impl TripletMap {
    /// An empty map recording views at least `min_view_spacing` apart.
    pub fn new(min_view_spacing: f64) -> Self {
        TripletMap {
            records: BTreeMap::new(),
            min_view_spacing,
        }
    }

    /// Record a view from `position` of every triplet among `seen` (landmark ids). Views
    /// closer than the spacing to any recorded one of the triplet are skipped (a covering
    /// of the places it was seen from, as a host that pools spread-out views keeps them).
    /// O(s³·v) for s landmarks seen and v views per triplet.
    pub fn record_view(&mut self, position: [f64; 2], seen: &[u32]) {
        let mut ids: Vec<u32> = seen.to_vec();
        ids.sort_unstable();
        ids.dedup();
        for i in 0..ids.len() {
            for j in i + 1..ids.len() {
                for k in j + 1..ids.len() {
                    let r = self.records.entry([ids[i], ids[j], ids[k]]).or_default();
                    if r.views
                        .iter()
                        .all(|v| dist(*v, position) >= self.min_view_spacing)
                    {
                        r.views.push(position);
                    }
                }
            }
        }
    }

    /// Set the present ISC of a triplet (from the host's qualitative map). Any order of the
    /// three ids is accepted.
    pub fn set_isc(&mut self, id: [u32; 3], isc: f64) -> Result<(), PlannerError> {
        if !(isc.is_finite() && (0.0..=1.0 + 1e-9).contains(&isc)) {
            return Err(PlannerError::invalid(
                format!("isc of {id:?}"),
                "must be in [0, 1]",
            ));
        }
        let key = canonical(id[0], id[1], id[2]).ok_or_else(|| {
            PlannerError::invalid(format!("triplet {id:?}"), "two equal landmarks")
        })?;
        self.records.entry(key).or_default().isc = Some(isc.min(1.0));
        Ok(())
    }

    /// Present ISC of a triplet (0 when unknown).
    pub fn isc(&self, key: &TripletKey) -> f64 {
        self.records.get(key).and_then(|r| r.isc).unwrap_or(0.0)
    }
}
