//! Who a caller is: the two bearer tokens (operator, worker), the one constant-time classifier
//! the gRPC API and the console share, and what it says ([`Access`]).

use crate::error::{CoordError, Result};

/// The two credentials: operators submit, cancel and ask for status; workers register, lease,
/// heartbeat, complete and fail. Neither can do the other's part.
#[derive(Debug, Clone, Default)]
pub struct Tokens {
    /// The operator token.
    pub operator: Option<String>,
    /// The worker token.
    pub worker: Option<String>,
}

impl Tokens {
    /// Both tokens, checked: none empty, not the same.
    pub fn new(operator: String, worker: String) -> Result<Self> {
        let t = Tokens {
            operator: Some(operator),
            worker: Some(worker),
        };
        t.check()?;
        Ok(t)
    }

    /// No tokens: every caller may do everything (loopback development only).
    pub fn none() -> Self {
        Tokens::default()
    }

    pub(crate) fn check(&self) -> Result<()> {
        match (&self.operator, &self.worker) {
            (None, None) => Ok(()),
            (Some(o), Some(w)) => {
                if o.is_empty() || w.is_empty() {
                    return Err(CoordError::Server("empty token refused".into()));
                }
                if o == w {
                    return Err(CoordError::Server(
                        "the operator and worker tokens must differ".into(),
                    ));
                }
                Ok(())
            }
            _ => Err(CoordError::Server(
                "give both an operator and a worker token, or neither".into(),
            )),
        }
    }

    /// Whether tokens are configured (else every caller may do everything).
    pub fn is_set(&self) -> bool {
        self.operator.is_some()
    }

    /// What `given` is, the one classifier of the gRPC API and the console (constant-time
    /// comparisons); with no tokens configured, every caller is an operator.
    pub fn classify(&self, given: &str) -> Access {
        match (&self.operator, &self.worker) {
            (Some(op), _) if same(given, op) => Access::Operator,
            (_, Some(wk)) if same(given, wk) => Access::Worker,
            (None, None) => Access::Operator,
            _ => Access::Wrong,
        }
    }
}

/// What a presented credential is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Access {
    /// The operator token, a live session, or no tokens configured (loopback development).
    Operator,
    /// The worker token: refused, as the gRPC API refuses it operator calls.
    Worker,
    /// A token that is neither, or a session that is unknown or expired.
    Wrong,
    /// Nothing presented.
    Missing,
}

impl Access {
    /// The refusal reason counted in `farm_requests_refused_total{rpc="console"}`.
    pub fn reason(self) -> &'static str {
        match self {
            Access::Operator => "none",
            Access::Worker => "wrong_role",
            Access::Wrong => "wrong_token",
            Access::Missing => "no_token",
        }
    }
}

/// Constant-time comparison: the token is a secret.
fn same(a: &str, b: &str) -> bool {
    a.len() == b.len()
        && a.bytes()
            .zip(b.bytes())
            .fold(0u8, |acc, (x, y)| acc | (x ^ y))
            == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens() -> Tokens {
        Tokens::new("op-secret".into(), "wk-secret".into()).unwrap()
    }

    #[test]
    fn only_the_operator_token_opens_the_console() {
        let t = tokens();
        assert_eq!(t.classify("op-secret"), Access::Operator);
        assert_eq!(t.classify("wk-secret"), Access::Worker);
        assert_eq!(t.classify("op-secre"), Access::Wrong);
        assert_eq!(t.classify(""), Access::Wrong);
        assert_eq!(Tokens::none().classify("x"), Access::Operator);
    }
}
