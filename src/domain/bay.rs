//! The trolley bay's parking spots: which trolley holds which spot ([`BayClaims`]).
//!
//! Owns the rule that a spot is never given to two trolleys and a trolley never holds two
//! spots. Pure: the spots' places come from the prepared map (`runtime::fleet::world`, laid out
//! so that no two parked trolleys overlap), the runtime says when a trolley claims or gives up
//! its spot; this module only keeps the book.
//!
//! A trolley holds its spot from the moment it is sent back to the bay (`returning`) until a
//! new trip takes it away, so a spot a trolley is driving to is never handed to a second one
//! on the way. A free trolley that simply stands on a spot (at start, before any trip) holds it
//! too. Rejected: deciding from positions alone which spots are free (a returning trolley is
//! far from its spot until it arrives, so two could be sent to the same one).

use std::collections::BTreeMap;

/// A spot's number: its index in the map's list of bay spots, nearest the bay's centre first.
pub type SpotId = u32;

/// Who holds which of `spots` bay spots. Both directions are kept in step: every operation
/// keeps "one trolley per spot, one spot per trolley".
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BayClaims {
    /// How many spots the bay has (ids `0..spots`).
    spots: u32,
    /// Spot → trolley.
    holder: BTreeMap<SpotId, u32>,
    /// Trolley → spot.
    held: BTreeMap<u32, SpotId>,
}

impl BayClaims {
    /// A bay of `spots` spots, all free.
    pub fn new(spots: u32) -> Self {
        Self {
            spots,
            ..Self::default()
        }
    }

    /// How many spots the bay has.
    pub fn spots(&self) -> u32 {
        self.spots
    }

    /// The spot `trolley` holds.
    pub fn spot_of(&self, trolley: u32) -> Option<SpotId> {
        self.held.get(&trolley).copied()
    }

    /// The trolley holding `spot`.
    pub fn holder(&self, spot: SpotId) -> Option<u32> {
        self.holder.get(&spot).copied()
    }

    /// Gives `trolley` a spot and answers it: the one it holds already; else `prefer` if that
    /// is a spot, free, and not `blocked`; else the lowest free spot that is not `blocked`
    /// (`blocked`: something else stands there, e.g. a trolley that holds no spot). `None` when
    /// every spot is held or blocked.
    pub fn claim(
        &mut self,
        trolley: u32,
        prefer: Option<SpotId>,
        blocked: impl Fn(SpotId) -> bool,
    ) -> Option<SpotId> {
        if let Some(s) = self.spot_of(trolley) {
            return Some(s);
        }
        let free = |s: SpotId| s < self.spots && !self.holder.contains_key(&s) && !blocked(s);
        let spot = prefer
            .filter(|&s| free(s))
            .or_else(|| (0..self.spots).find(|&s| free(s)))?;
        self.holder.insert(spot, trolley);
        self.held.insert(trolley, spot);
        Some(spot)
    }

    /// `trolley` gives up its spot (a new trip took it away); answers the spot it held.
    pub fn release(&mut self, trolley: u32) -> Option<SpotId> {
        let spot = self.held.remove(&trolley)?;
        self.holder.remove(&spot);
        Some(spot)
    }

    /// A bay of `spots` spots (a new map version) keeping the claims that still name a spot;
    /// the trolleys whose spot is gone lose it, and are answered.
    pub fn resize(&mut self, spots: u32) -> Vec<u32> {
        self.spots = spots;
        let gone: Vec<u32> = self
            .held
            .iter()
            .filter(|&(_, &s)| s >= spots)
            .map(|(&t, _)| t)
            .collect();
        for t in &gone {
            self.release(*t);
        }
        gone
    }

    /// Every claim, spot → trolley, in spot order.
    pub fn claims(&self) -> impl Iterator<Item = (SpotId, u32)> + '_ {
        self.holder.iter().map(|(&s, &t)| (s, t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn spots_go_lowest_first_and_once() {
        let mut b = BayClaims::new(3);
        assert_eq!(b.claim(7, None, |_| false), Some(0));
        // Asking again answers the same spot, it takes no second one.
        assert_eq!(b.claim(7, Some(2), |_| false), Some(0));
        assert_eq!(b.claim(8, Some(0), |_| false), Some(1), "0 is held");
        assert_eq!(b.claim(9, None, |s| s == 2), None, "2 is blocked");
        assert_eq!(b.claim(9, Some(2), |_| false), Some(2));
        assert_eq!(b.claim(10, None, |_| false), None, "the bay is full");
        assert_eq!(b.release(8), Some(1));
        assert_eq!(b.release(8), None);
        assert_eq!(b.claim(10, Some(7), |_| false), Some(1), "7 is no spot");
        assert_eq!(b.holder(1), Some(10));
        assert_eq!(b.spot_of(9), Some(2));
        assert_eq!(b.resize(2), vec![9]);
        assert_eq!(b.spot_of(9), None);
        assert_eq!(b.claims().collect::<Vec<_>>(), vec![(0, 7), (1, 10)]);
    }

    #[derive(Debug, Clone)]
    enum Op {
        Claim(u32, Option<u32>, u32),
        Release(u32),
        Resize(u32),
    }

    fn op() -> impl Strategy<Value = Op> {
        prop_oneof![
            4 => (0u32..12, proptest::option::of(0u32..10), 0u32..4)
                .prop_map(|(t, p, b)| Op::Claim(t, p, b)),
            2 => (0u32..12).prop_map(Op::Release),
            1 => (0u32..10).prop_map(Op::Resize),
        ]
    }

    proptest! {
        /// Whatever happens: a spot has at most one holder, a trolley at most one spot, both
        /// directions agree, every held spot exists, a claim never answers a held, blocked or
        /// missing spot, and it only fails when every spot is held or blocked.
        #[test]
        fn a_spot_is_never_given_to_two_trolleys(
            spots in 0u32..8,
            ops in proptest::collection::vec(op(), 0..80),
        ) {
            let mut b = BayClaims::new(spots);
            for o in ops {
                match o {
                    Op::Claim(t, prefer, blocked) => {
                        let before = b.clone();
                        let is_blocked = |s: u32| blocked > 0 && s.is_multiple_of(blocked);
                        let got = b.claim(t, prefer, is_blocked);
                        match (before.spot_of(t), got) {
                            (Some(had), got) => prop_assert_eq!(got, Some(had)),
                            (None, Some(s)) => {
                                prop_assert!(s < b.spots());
                                prop_assert_eq!(before.holder(s), None);
                                prop_assert!(!is_blocked(s));
                                if let Some(p) = prefer
                                    && p < b.spots() && before.holder(p).is_none() && !is_blocked(p)
                                {
                                    prop_assert_eq!(s, p, "the preferred spot was free");
                                }
                            }
                            (None, None) => {
                                prop_assert!((0..b.spots())
                                    .all(|s| before.holder(s).is_some() || is_blocked(s)));
                                prop_assert_eq!(&b, &before);
                            }
                        }
                    }
                    Op::Release(t) => {
                        let had = b.spot_of(t);
                        prop_assert_eq!(b.release(t), had);
                        prop_assert_eq!(b.spot_of(t), None);
                    }
                    Op::Resize(n) => {
                        for t in b.resize(n) {
                            prop_assert_eq!(b.spot_of(t), None);
                        }
                    }
                }
                let claims: Vec<(u32, u32)> = b.claims().collect();
                let mut trolleys: Vec<u32> = claims.iter().map(|c| c.1).collect();
                trolleys.sort_unstable();
                trolleys.dedup();
                prop_assert_eq!(trolleys.len(), claims.len(), "a trolley holds two spots");
                for (s, t) in claims {
                    prop_assert!(s < b.spots());
                    prop_assert_eq!(b.spot_of(t), Some(s));
                }
            }
        }
    }
}
