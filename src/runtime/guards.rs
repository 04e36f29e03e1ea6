//! Auth guards: one [`CancellationToken`] per credential (device token or login session), for
//! the long-lived connections that authenticated with it. Ending the credential (revoke,
//! rotate, logout, expiry) cancels its token, so a WebSocket opened with it closes at once.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use tokio_util::sync::CancellationToken;

/// Credential id → the parent token of every guard handed out for it. Cheap to clone.
#[derive(Debug, Clone, Default)]
pub struct AuthGuards {
    map: Arc<Mutex<HashMap<i64, CancellationToken>>>,
}

impl AuthGuards {
    /// A guard for credential `id`: a child of its parent token. `alive` is asked under the
    /// lock, so a credential ended between authentication and this call gives an already
    /// cancelled guard instead of one that never fires. The second value is the parent token
    /// when this call made it (the caller may arm an expiry timer on it).
    pub fn guard(
        &self,
        id: i64,
        alive: impl FnOnce() -> bool,
    ) -> (CancellationToken, Option<CancellationToken>) {
        let mut map = self.map.lock().unwrap_or_else(|e| e.into_inner());
        if !alive() {
            let dead = CancellationToken::new();
            dead.cancel();
            return (dead, None);
        }
        let mut made = None;
        let parent = map.entry(id).or_insert_with(|| {
            let t = CancellationToken::new();
            made = Some(t.clone());
            t
        });
        (parent.child_token(), made)
    }

    /// Cancels every guard of credential `id`. Call it after the credential stopped
    /// authenticating, never before (see [`AuthGuards::guard`]).
    pub fn end(&self, id: i64) {
        let parent = self
            .map
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .remove(&id);
        if let Some(t) = parent {
            t.cancel();
        }
    }

    /// How many credentials have guards (tests).
    pub fn len(&self) -> usize {
        self.map.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    /// Whether no credential has a guard.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ending_cancels_every_guard_of_that_credential_only() {
        let g = AuthGuards::default();
        let (a1, made) = g.guard(1, || true);
        assert!(made.is_some());
        let (a2, made) = g.guard(1, || true);
        assert!(made.is_none(), "one parent per credential");
        let (b, _) = g.guard(2, || true);
        g.end(1);
        assert!(a1.is_cancelled() && a2.is_cancelled());
        assert!(!b.is_cancelled());
        assert_eq!(g.len(), 1);
    }

    #[test]
    fn a_credential_already_dead_gives_a_cancelled_guard() {
        let g = AuthGuards::default();
        let (t, made) = g.guard(7, || false);
        assert!(t.is_cancelled());
        assert!(made.is_none());
        assert!(g.is_empty());
    }

    #[test]
    fn a_new_guard_after_the_end_is_fresh() {
        let g = AuthGuards::default();
        let (old, _) = g.guard(3, || true);
        g.end(3);
        let (new, made) = g.guard(3, || true);
        assert!(old.is_cancelled());
        assert!(!new.is_cancelled());
        assert!(made.is_some());
    }
}
