//! The live view: the recorder's channels served over Foxglove's WebSocket
//! protocol (subprotocol `foxglove.sdk.v1`) while the loop runs (cargo feature
//! `view`).
//!
//! The server is the Foxglove SDK's own: it runs on its own threads, and each
//! connected client has a bounded queue of [`ViewOptions::backlog`] messages
//! from which the oldest are dropped when the client does not keep up, so a
//! slow or stalled viewer never slows the recorder, let alone the control
//! loop (which only hands each step to the recorder's queue).

use foxglove::Context;
use std::sync::Arc;

/// Where the live view listens.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ViewOptions {
    /// Host to bind (default `127.0.0.1`: localhost only).
    pub host: String,
    /// TCP port (default 8765, Foxglove's; 0 picks a free one).
    pub port: u16,
    /// Messages queued per client before the oldest are dropped (≥ 1).
    pub backlog: usize,
}

impl Default for ViewOptions {
    fn default() -> Self {
        ViewOptions {
            host: "127.0.0.1".into(),
            port: 8765,
            backlog: 1024,
        }
    }
}

impl ViewOptions {
    /// `PORT`, `HOST:PORT` or empty (the defaults).
    pub fn parse(s: &str) -> Result<Self, String> {
        let d = ViewOptions::default();
        let s = s.trim();
        if s.is_empty() {
            return Ok(d);
        }
        let (host, port) = match s.rsplit_once(':') {
            Some((h, p)) => (h.trim_matches(['[', ']']).to_string(), p),
            None => (d.host.clone(), s),
        };
        if host.is_empty() {
            return Err(format!("view address `{s}`: the host is empty"));
        }
        let port = port
            .parse::<u16>()
            .map_err(|_| format!("view address `{s}`: `{port}` is not a TCP port (0–65535)"))?;
        Ok(ViewOptions { host, port, ..d })
    }

    /// Whether this build can serve a live view (cargo feature `view`).
    pub const fn available() -> bool {
        cfg!(feature = "view")
    }

    /// Why this build cannot serve the view at this address (`None` when
    /// it can): the message names the address and how to build with it.
    pub fn unavailable(&self) -> Option<String> {
        (!Self::available()).then(|| {
            format!(
                "cannot serve the live view on {}:{}: this build has no live view \
                 (build with `cargo build --release --features view`)",
                self.host, self.port
            )
        })
    }
}

/// A running server; stopped when dropped (at once: clients see the
/// connection close).
pub(crate) struct ViewServer {
    #[cfg(feature = "view")]
    handle: Option<foxglove::WebSocketServerHandle>,
    port: u16,
}

impl ViewServer {
    /// Serve every channel of `ctx`.
    #[cfg(feature = "view")]
    pub(crate) fn start(ctx: &Arc<Context>, v: &ViewOptions, name: &str) -> Result<Self, String> {
        let handle = foxglove::WebSocketServer::new()
            .name(name)
            .context(ctx)
            .bind(v.host.clone(), v.port)
            .message_backlog_size(v.backlog.max(1))
            .start_blocking()
            .map_err(|e| format!("cannot serve the live view on {}:{}: {e}", v.host, v.port))?;
        let port = handle.port();
        Ok(ViewServer {
            handle: Some(handle),
            port,
        })
    }

    /// Without the `view` feature: an error saying how to build with it.
    #[cfg(not(feature = "view"))]
    pub(crate) fn start(_ctx: &Arc<Context>, v: &ViewOptions, _name: &str) -> Result<Self, String> {
        Err(v.unavailable().unwrap_or_default())
    }

    /// The bound port.
    pub(crate) fn port(&self) -> u16 {
        self.port
    }
}

impl Drop for ViewServer {
    fn drop(&mut self) {
        #[cfg(feature = "view")]
        if let Some(h) = self.handle.take() {
            // Stop, and abort the client tasks still running (dropping the
            // shutdown handle) rather than wait for them: a stalled viewer
            // would never let a graceful shutdown finish.
            drop(h.stop());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_parse_or_say_why_not() {
        let d = ViewOptions::default();
        assert_eq!(ViewOptions::parse("").unwrap(), d);
        assert_eq!(ViewOptions::parse("9000").unwrap().port, 9000);
        let v = ViewOptions::parse("0.0.0.0:0").unwrap();
        assert_eq!((v.host.as_str(), v.port), ("0.0.0.0", 0));
        assert_eq!(ViewOptions::parse("[::1]:8765").unwrap().host, "::1");
        for bad in ["70000", "host:", ":80", "a:b", "-1"] {
            let e = ViewOptions::parse(bad).unwrap_err();
            assert!(e.contains("view address"), "{bad}: {e}");
        }
    }
}
