//! The open sessions: at most [`MAX_SESSIONS`], each found by a random id. A new
//! session replaces the least recently used one that runs no edit and has been
//! left alone for [`EVICT_AFTER`]; when there is none, creating one is a 503, so
//! that someone creating sessions in a loop cannot close a person's open page.

use crate::error::{ApiError, ApiResult, lock};
use crate::session::Session;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Sessions kept at once ([`idrag_limits::STUDIO_SESSIONS`]).
pub(crate) const MAX_SESSIONS: usize = idrag_limits::STUDIO_SESSIONS.max as usize;
/// How long a session must be idle before a new session may replace it.
pub(crate) const EVICT_AFTER: Duration = Duration::from_secs(120);

pub(crate) struct Sessions {
    open: Mutex<HashMap<String, Arc<Mutex<Session>>>>,
    max: usize,
    evict_after: Duration,
}

impl Default for Sessions {
    fn default() -> Self {
        Sessions::new(MAX_SESSIONS, EVICT_AFTER)
    }
}

impl Sessions {
    pub(crate) fn new(max: usize, evict_after: Duration) -> Sessions {
        Sessions {
            open: Mutex::new(HashMap::new()),
            max,
            evict_after,
        }
    }

    /// A new session at θ0 and its id, replacing an idle one when all are taken.
    pub(crate) fn create(&self, theta0: Vec<f64>) -> ApiResult<(String, Arc<Mutex<Session>>)> {
        let id = format!("{:016x}", rand::random::<u64>());
        let session = Arc::new(Mutex::new(Session::new(theta0)));
        let mut all = lock(&self.open);
        while all.len() >= self.max {
            let oldest = all
                .iter()
                .filter(|(_, s)| {
                    let s = lock(s);
                    !s.running() && s.last_used.elapsed() >= self.evict_after
                })
                .min_by_key(|(_, s)| lock(s).last_used)
                .map(|(k, _)| k.clone());
            match oldest {
                Some(k) => all.remove(&k),
                None => {
                    return Err(ApiError::busy(format!(
                        "the studio has {} sessions open, all used in the last {} s; try again later",
                        self.max,
                        self.evict_after.as_secs()
                    )));
                }
            };
        }
        all.insert(id.clone(), session.clone());
        Ok((id, session))
    }

    /// The session `id`, marked as used now; a 404 when there is none.
    pub(crate) fn get(&self, id: &str) -> ApiResult<Arc<Mutex<Session>>> {
        let s = lock(&self.open).get(id).cloned().ok_or_else(|| {
            ApiError::not_found(format!(
                "no session `{id}` (it may have expired: reload the page)"
            ))
        })?;
        lock(&s).last_used = Instant::now();
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_studio_replaces_only_an_idle_session() {
        let sessions = Sessions::new(2, Duration::from_millis(500));
        let (a, _) = sessions.create(vec![0.0]).unwrap();
        let (b, _) = sessions.create(vec![1.0]).unwrap();
        // Both were used just now: no room.
        let full = sessions.create(vec![2.0]).map(|_| ()).unwrap_err();
        assert_eq!(full.status, axum::http::StatusCode::SERVICE_UNAVAILABLE);
        std::thread::sleep(Duration::from_millis(700));
        // `b` is used again, so `a` is the one replaced.
        sessions.get(&b).unwrap();
        let (c, s) = sessions.create(vec![2.0]).unwrap();
        assert_eq!(lock(&s).theta(), &[2.0]);
        assert_eq!(
            sessions.get(&a).map(|_| ()).unwrap_err().status,
            axum::http::StatusCode::NOT_FOUND
        );
        assert!(sessions.get(&b).is_ok() && sessions.get(&c).is_ok());
    }
}
