//! Access (issue 18): who is calling, and what the caller's [`Role`] allows.
//!
//! - **Open server**: no users in the database and no `--token`. Everything is allowed, as
//!   before users existed; the author of a change is the `X-User` header, else `anonymous`.
//!   `serve` refuses to run open on an address other than loopback unless `--open` is given.
//! - **Closed server**: once a user exists (`paracal user add`) or `--token` is given. Every
//!   `/api` request brings a token, as `Authorization: Bearer <token>` or the dashboard's
//!   sign-in cookie, except the public routes (`/api/health`, `/api/openapi.json`,
//!   `/api/session`, the dashboard's files). With `--public-read`, reads need none. Viewers
//!   read; engineers also write (upload, run jobs, archive, restore); admins also purge and
//!   manage users. A `--token` is an engineer. The author of a change is the authenticated
//!   user; `X-User` is ignored.
//!
//! Tokens are checked by [`users::authenticate`] once, then remembered by their SHA-256 for
//! ten minutes; the user's row is read on every request, so a revocation takes effect at
//! once. Repeated failures from one address are slowed down ([`Throttle`]).

use std::collections::HashMap;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use axum::extract::{ConnectInfo, FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use sha2::{Digest, Sha256};

use super::{ApiError, AppState};
use crate::users::{self, Role};

/// The dashboard's sign-in cookie (`POST /api/session`).
pub const SESSION_COOKIE: &str = "paracal_session";

/// Who made a request (request extension set by [`authenticate`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Caller {
    /// The authenticated user and role; `None` when no token was needed or sent.
    pub user: Option<(String, Role)>,
    /// The server is open (no users, no `--token`): everything is allowed.
    pub open: bool,
}

impl Caller {
    /// Whether the caller may do what `role` may.
    pub fn may(&self, role: Role) -> bool {
        self.open || self.user.as_ref().is_some_and(|(_, r)| *r >= role)
    }

    /// 403 (or 401 without a user) unless the caller may do what `role` may; `what` says
    /// what was asked.
    pub fn require(&self, role: Role, what: &str) -> Result<(), ApiError> {
        if self.may(role) {
            return Ok(());
        }
        Err(match &self.user {
            None => ApiError::unauthorized(format!(
                "{what} needs a signed-in {role}: send Authorization: Bearer <token>"
            )),
            Some((name, r)) => ApiError::forbidden(format!(
                "{what} needs the {role} role; {name} has the {r} role"
            )),
        })
    }
}

/// Shared state of the access checks (one per server).
#[derive(Default)]
pub struct Access {
    /// Whether any user exists, with when it was read: a user added by `paracal user add` on a
    /// running server closes it within [`USERS_TTL`].
    users_exist: Mutex<Option<(Instant, bool)>>,
    /// SHA-256 of a verified token -> (user id, when verified).
    verified: Mutex<HashMap<[u8; 32], (i64, Instant)>>,
    throttle: Throttle,
}

const USERS_TTL: Duration = Duration::from_secs(2);
const VERIFIED_TTL: Duration = Duration::from_secs(600);

impl Access {
    /// Forget what is known of the users (after one was added or revoked here).
    pub fn users_changed(&self) {
        *lock(&self.users_exist) = None;
        lock(&self.verified).clear();
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    // A panic while holding one of these maps leaves nothing half-done worth refusing over.
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// Failed sign-ins per address: the first [`Throttle::FREE`] cost nothing; after that each
/// further try must wait 1, 2, 4 ... up to 60 s after the last failure, and is answered 429
/// with `Retry-After` without being checked. A success, or 15 quiet minutes, forgets them.
#[derive(Default)]
pub struct Throttle {
    failures: Mutex<HashMap<IpAddr, (u32, Instant)>>,
}

impl Throttle {
    pub const FREE: u32 = 5;
    const FORGET: Duration = Duration::from_secs(900);
    const MAX_WAIT: Duration = Duration::from_secs(60);

    fn wait(count: u32) -> Duration {
        if count < Self::FREE {
            return Duration::ZERO;
        }
        Duration::from_secs(1u64 << (count - Self::FREE).min(6)).min(Self::MAX_WAIT)
    }

    /// How long this address must still wait, when it must.
    pub fn blocked(&self, ip: IpAddr) -> Option<Duration> {
        let map = lock(&self.failures);
        let (count, last) = *map.get(&ip)?;
        let left = Self::wait(count).checked_sub(last.elapsed())?;
        (!left.is_zero()).then_some(left)
    }

    pub fn failed(&self, ip: IpAddr) {
        let mut map = lock(&self.failures);
        if map.len() > 10_000 {
            map.retain(|_, (_, last)| last.elapsed() < Self::FORGET);
        }
        let e = map.entry(ip).or_insert((0, Instant::now()));
        if e.1.elapsed() > Self::FORGET {
            e.0 = 0;
        }
        e.0 += 1;
        e.1 = Instant::now();
    }

    pub fn succeeded(&self, ip: IpAddr) {
        lock(&self.failures).remove(&ip);
    }
}

/// Compares without an early exit, so response times do not reveal how much of a guess was
/// right.
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The token a request brings: `Authorization: Bearer`, else the sign-in cookie.
pub fn presented_token(headers: &HeaderMap) -> Option<String> {
    if let Some(v) = headers.get(header::AUTHORIZATION) {
        let v = v.to_str().ok()?;
        return v
            .strip_prefix("Bearer ")
            .or_else(|| v.strip_prefix("bearer "))
            .map(|t| t.trim().to_string())
            .filter(|t| !t.is_empty());
    }
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == SESSION_COOKIE)
        .map(|(_, v)| v.trim().to_string())
        .filter(|t| !t.is_empty())
}

/// The address a request came from (the socket's peer; requests without a socket, as in
/// tests calling the router directly, share one).
fn peer_ip(extensions: &axum::http::Extensions) -> IpAddr {
    extensions
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip())
        .unwrap_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED))
}

/// Whether the server is closed (a user exists or `--token` was given).
pub async fn closed(state: &AppState) -> Result<bool, ApiError> {
    if !state.config.tokens.is_empty() {
        return Ok(true);
    }
    if let Some((at, exist)) = *lock(&state.access.users_exist) {
        if at.elapsed() < USERS_TTL {
            return Ok(exist);
        }
    }
    let exist = users::any(&state.db).await?;
    *lock(&state.access.users_exist) = Some((Instant::now(), exist));
    Ok(exist)
}

/// The user a token belongs to: a `--token` (an engineer), else an active user of the
/// database. `None` for a token nobody has.
pub async fn resolve(state: &AppState, token: &str) -> Result<Option<(String, Role)>, ApiError> {
    if let Some(t) = state
        .config
        .tokens
        .iter()
        .find(|t| same_secret(t.secret.as_bytes(), token.as_bytes()))
    {
        return Ok(Some((t.name.clone(), Role::Engineer)));
    }
    let key: [u8; 32] = Sha256::digest(token.as_bytes()).into();
    let known = lock(&state.access.verified)
        .get(&key)
        .filter(|(_, at)| at.elapsed() < VERIFIED_TTL)
        .map(|(id, _)| *id);
    let user = match known {
        Some(id) => users::active_by_id(&state.db, id).await?,
        None => users::authenticate(&state.db, token).await?,
    };
    let mut cache = lock(&state.access.verified);
    match &user {
        Some(u) if known.is_none() => {
            cache.insert(key, (u.id, Instant::now()));
        }
        None => {
            cache.remove(&key);
        }
        _ => {}
    }
    Ok(user.map(|u| (u.name, u.role)))
}

/// Checks a presented token against the throttle: 429 while the address must wait, 401 (and
/// one more failure) when nobody has it.
///
/// A user's token that signed in within [`VERIFIED_TTL`] passes even while its address must
/// wait: one client with an old token (or one user behind the lab's NAT) must not lock every
/// signed-in user at that address out. This gives a guesser nothing: a user token carries
/// 256 random bits (`users.rs`), so only its holder can present one that is in the cache.
/// The `--token` secrets, which a lab may choose short, get no such pass.
pub async fn sign_in(
    state: &AppState,
    ip: IpAddr,
    token: &str,
) -> Result<(String, Role), ApiError> {
    let blocked = state.access.throttle.blocked(ip);
    if let Some(left) = blocked {
        let key: [u8; 32] = Sha256::digest(token.as_bytes()).into();
        let recently_verified = lock(&state.access.verified)
            .get(&key)
            .is_some_and(|(_, at)| at.elapsed() < VERIFIED_TTL);
        if !recently_verified {
            return Err(too_many(left));
        }
    }
    match resolve(state, token).await? {
        Some(user) => {
            // A pass while blocked does not forgive the address' failures: the guesser
            // behind it would be let off by the other user's requests.
            if blocked.is_none() {
                state.access.throttle.succeeded(ip);
            }
            Ok(user)
        }
        None => {
            state.access.throttle.failed(ip);
            Err(ApiError::unauthorized(
                "the token is not valid (unknown or revoked)",
            ))
        }
    }
}

fn too_many(left: Duration) -> ApiError {
    let secs = left.as_secs_f64().ceil().max(1.0) as u64;
    ApiError::new(
        StatusCode::TOO_MANY_REQUESTS,
        format!("too many failed sign-ins from this address; try again in {secs} s"),
    )
    .with_retry_after(secs)
}

/// Routes that need no token on a closed server: the dashboard's files, liveness, the API
/// document and the sign-in itself.
pub fn is_public(path: &str) -> bool {
    !path.starts_with("/api/")
        || matches!(path, "/api/health" | "/api/openapi.json" | "/api/session")
}

/// The access middleware ([module docs](self)): sets [`Caller`] on every request it lets
/// through.
pub async fn authenticate(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let ask = Asked {
        path: req.uri().path().to_string(),
        method: req.method().clone(),
        token: presented_token(req.headers()),
        ip: peer_ip(req.extensions()),
    };
    match caller(&state, ask).await {
        Ok(c) => {
            req.extensions_mut().insert(c);
            next.run(req).await
        }
        Err(e) => e.into_response(),
    }
}

/// What the access check needs of a request (the body stays out of the await).
struct Asked {
    path: String,
    method: Method,
    token: Option<String>,
    ip: IpAddr,
}

async fn caller(state: &AppState, ask: Asked) -> Result<Caller, ApiError> {
    let nobody = Caller {
        user: None,
        open: false,
    };
    if is_public(&ask.path) {
        // Public routes never fail on a stale cookie (the sign-in page must load); the
        // session routes read the token themselves.
        return Ok(nobody);
    }
    if !closed(state).await? {
        return Ok(Caller {
            user: None,
            open: true,
        });
    }
    let is_read = matches!(ask.method, Method::GET | Method::HEAD | Method::OPTIONS);
    let caller = match &ask.token {
        Some(token) => Caller {
            user: Some(sign_in(state, ask.ip, token).await?),
            open: false,
        },
        None if is_read && state.config.public_read => nobody,
        None => {
            return Err(ApiError::unauthorized(if is_read {
                "this server needs a token: send Authorization: Bearer <token>, or sign in on \
                 the dashboard"
            } else {
                "this server needs a token for changes: send Authorization: Bearer <token>"
            }))
        }
    };
    // Route-level rights; the purges check theirs in the handler (a query parameter).
    let need = if ask.path.starts_with("/api/users") {
        Role::Admin
    } else if is_read {
        Role::Viewer
    } else {
        Role::Engineer
    };
    if need > Role::Viewer {
        caller.require(need, &format!("{} {}", ask.method, ask.path))?;
    }
    Ok(caller)
}

/// The address a request came from, as an extractor.
pub struct ClientIp(pub IpAddr);

impl<S: Send + Sync> FromRequestParts<S> for ClientIp {
    type Rejection = std::convert::Infallible;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        Ok(ClientIp(peer_ip(&parts.extensions)))
    }
}

impl<S: Send + Sync> FromRequestParts<S> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _: &S) -> Result<Self, Self::Rejection> {
        parts
            .extensions
            .get::<Caller>()
            .cloned()
            .ok_or_else(|| ApiError::internal("the access middleware did not run"))
    }
}

/// Who made a change, as the history records it: the authenticated user; on an open server
/// the `X-User` header (trimmed, at most 100 characters), else `anonymous`.
#[derive(Debug, Clone)]
pub struct Actor(pub String);

impl<S: Send + Sync> FromRequestParts<S> for Actor {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, s: &S) -> Result<Self, Self::Rejection> {
        let caller = Caller::from_request_parts(parts, s).await?;
        if let Some((name, _)) = caller.user {
            return Ok(Actor(name));
        }
        if caller.open {
            if let Some(v) = parts.headers.get("x-user") {
                let name = v
                    .to_str()
                    .map_err(|_| ApiError::bad_request("X-User must be plain ASCII text"))?
                    .trim();
                if name.chars().count() > 100 {
                    return Err(ApiError::bad_request(
                        "X-User is longer than 100 characters",
                    ));
                }
                if !name.is_empty() {
                    return Ok(Actor(name.to_string()));
                }
            }
        }
        Ok(Actor("anonymous".into()))
    }
}

/// `Set-Cookie` for the sign-in: HttpOnly (scripts never see the token), SameSite=Strict (no
/// other site's page sends it), for the browser session only.
pub fn session_cookie(token: &str) -> Option<HeaderValue> {
    let safe = token
        .bytes()
        .all(|b| b.is_ascii_graphic() && !matches!(b, b';' | b',' | b'"' | b'\\'));
    if !safe {
        return None;
    }
    HeaderValue::from_str(&format!(
        "{SESSION_COOKIE}={token}; HttpOnly; SameSite=Strict; Path=/"
    ))
    .ok()
}

pub fn clear_session_cookie() -> HeaderValue {
    HeaderValue::from_static("paracal_session=; HttpOnly; SameSite=Strict; Path=/; Max-Age=0")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_compare_exactly() {
        assert!(same_secret(b"abc", b"abc"));
        assert!(!same_secret(b"abc", b"abd"));
        assert!(!same_secret(b"abc", b"abcd"));
        assert!(!same_secret(b"", b"a"));
    }

    #[test]
    fn failures_are_free_then_doubling_then_capped() {
        let waits: Vec<u64> = (0..14).map(|n| Throttle::wait(n).as_secs()).collect();
        assert_eq!(waits, [0, 0, 0, 0, 0, 1, 2, 4, 8, 16, 32, 60, 60, 60]);
        let t = Throttle::default();
        let ip: IpAddr = "10.0.0.7".parse().unwrap();
        for _ in 0..Throttle::FREE - 1 {
            t.failed(ip);
        }
        assert_eq!(t.blocked(ip), None);
        t.failed(ip);
        assert!(t.blocked(ip).is_some());
        assert_eq!(t.blocked("10.0.0.8".parse().unwrap()), None);
        t.succeeded(ip);
        assert_eq!(t.blocked(ip), None);
    }

    #[test]
    fn tokens_come_from_the_header_or_the_cookie() {
        let mut h = HeaderMap::new();
        assert_eq!(presented_token(&h), None);
        h.insert(
            header::COOKIE,
            "a=1; paracal_session=pc_x ; b=2".parse().unwrap(),
        );
        assert_eq!(presented_token(&h).as_deref(), Some("pc_x"));
        h.insert(header::AUTHORIZATION, "Bearer s3cret".parse().unwrap());
        assert_eq!(presented_token(&h).as_deref(), Some("s3cret"));
        h.insert(header::AUTHORIZATION, "Basic YTpi".parse().unwrap());
        assert_eq!(presented_token(&h), None);
        assert!(session_cookie("pc_ab_12").is_some());
        assert!(session_cookie("a;b").is_none());
    }
}
