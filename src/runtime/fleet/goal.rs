//! The order the trip controller gives a trolley task (over a `watch`: the latest order wins).

use nalgebra::Point2;

use crate::geometry::Real;

/// What the controller wants a trolley to do. A new `seq` is a new order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// Increases with every order.
    pub seq: u64,
    /// Drive here, reached within the tolerance [m]; `None`: stay.
    pub target: Option<(Point2<Real>, Real)>,
    /// Put the trolley here first (restore) [m].
    pub place_at: Option<Point2<Real>>,
    /// Whether the way may lead through queue lanes (to a slot, a waiting spot or a till);
    /// otherwise it keeps out of them where it can (`MapState::through`).
    pub lanes: bool,
}
