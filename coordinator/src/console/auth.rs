//! Who may open the console, with the gRPC API's rules: the operator token (as a bearer header,
//! or typed once into the login form, which sets an HttpOnly session cookie), never the worker
//! token; sessions that expire, a bounded session table, and a login rate. Plain code over a
//! millisecond clock, tested offline.

use std::collections::HashMap;

use crate::error::Result;
use crate::ids::random_u64;

/// The session cookie's name.
pub const COOKIE: &str = "farm_console";
/// A session lasts this long (ms) from its login: a working day.
pub const SESSION_MS: u64 = 12 * 3600 * 1000;
/// Most open sessions; the oldest goes when a login needs room.
pub const MAX_SESSIONS: usize = 1024;
/// Login attempts admitted at once after a quiet spell, and per second after that: a person
/// never notices, a script guessing tokens gets nowhere (and a token has 128+ bits anyway).
pub const LOGIN_BURST: f64 = 10.0;
/// See [`LOGIN_BURST`].
pub const LOGIN_PER_S: f64 = 2.0;

pub use crate::tokens::Access;

/// The value of cookie `name` in a `Cookie:` header.
pub fn cookie<'a>(header: &'a str, name: &str) -> Option<&'a str> {
    header.split(';').find_map(|kv| {
        let (k, v) = kv.trim().split_once('=')?;
        (k == name).then_some(v)
    })
}

/// Open sessions: random ids → expiry (ms).
#[derive(Debug, Default)]
pub struct Sessions {
    open: HashMap<String, u64>,
    bucket: (f64, u64),
}

impl Sessions {
    /// None open; a full login bucket.
    pub fn new(now_ms: u64) -> Self {
        Sessions {
            open: HashMap::new(),
            bucket: (LOGIN_BURST, now_ms),
        }
    }

    /// Takes one login attempt from the bucket; false: too many, try later.
    pub fn admit_attempt(&mut self, now_ms: u64) -> bool {
        let (tokens, at) = self.bucket;
        let refill = now_ms.saturating_sub(at) as f64 / 1000.0 * LOGIN_PER_S;
        let tokens = (tokens + refill).min(LOGIN_BURST);
        if tokens < 1.0 {
            self.bucket = (tokens, now_ms);
            return false;
        }
        self.bucket = (tokens - 1.0, now_ms);
        true
    }

    /// Opens a session; its id is 128 random bits, the only thing the cookie carries.
    pub fn open(&mut self, now_ms: u64) -> Result<String> {
        self.open.retain(|_, exp| *exp > now_ms);
        if self.open.len() >= MAX_SESSIONS {
            if let Some(oldest) = self
                .open
                .iter()
                .min_by_key(|(id, exp)| (**exp, (*id).clone()))
                .map(|(id, _)| id.clone())
            {
                self.open.remove(&oldest);
            }
        }
        let id = format!("{:016x}{:016x}", random_u64()?, random_u64()?);
        self.open.insert(id.clone(), now_ms + SESSION_MS);
        debug_assert!(self.open.len() <= MAX_SESSIONS);
        Ok(id)
    }

    /// Whether `id` is a live session.
    pub fn is_live(&self, id: &str, now_ms: u64) -> bool {
        self.open.get(id).is_some_and(|exp| *exp > now_ms)
    }

    /// Ends a session (logout).
    pub fn close(&mut self, id: &str) {
        self.open.remove(id);
    }

    /// Sessions open (expired ones included until the next login sweeps them).
    pub fn len(&self) -> usize {
        self.open.len()
    }

    /// True when none is open.
    pub fn is_empty(&self) -> bool {
        self.open.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_session_expires_and_a_closed_one_is_gone() {
        let mut s = Sessions::new(0);
        let id = s.open(1_000).unwrap();
        assert_eq!(id.len(), 32);
        assert!(s.is_live(&id, 1_000 + SESSION_MS - 1));
        assert!(!s.is_live(&id, 1_000 + SESSION_MS));
        assert!(!s.is_live("0123", 2_000));
        s.close(&id);
        assert!(!s.is_live(&id, 2_000));
    }

    #[test]
    fn the_session_table_is_bounded_and_drops_the_oldest() {
        let mut s = Sessions::new(0);
        let first = s.open(0).unwrap();
        for k in 1..=MAX_SESSIONS as u64 {
            s.open(k).unwrap();
        }
        assert_eq!(s.len(), MAX_SESSIONS);
        assert!(!s.is_live(&first, MAX_SESSIONS as u64 + 1));
    }

    #[test]
    fn logins_are_rate_limited_and_the_bucket_refills() {
        let mut s = Sessions::new(0);
        let admitted = (0..100).filter(|_| s.admit_attempt(0)).count();
        assert_eq!(admitted, LOGIN_BURST as usize);
        assert!(!s.admit_attempt(100));
        assert!(s.admit_attempt(1_000), "two a second refill");
    }

    #[test]
    fn cookies_are_found_by_exact_name() {
        let h = "a=1; farm_console_x=2; farm_console=abc; z=9";
        assert_eq!(cookie(h, COOKIE), Some("abc"));
        assert_eq!(cookie("farm_consolex=1", COOKIE), None);
    }
}
