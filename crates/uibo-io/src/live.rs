//! The live view: the Foxglove SDK's WebSocket server, publishing the channels of a file while
//! the work that writes it runs (docs/outputs.md, "Live view").
//!
//! [`LiveServer::bind`] binds the address before any work starts (a taken port is an error that
//! names it) and serves Foxglove's WebSocket protocol (subprotocol `foxglove.sdk.v1`) with the
//! `time` capability: the server broadcasts the simulated time of what it sends, so Foxglove's
//! timeline and Plot panel follow the simulation, not the wall clock. A [`LiveStream`] is the
//! set of channels of one trial on the server's context, created (and advertised) up front so a
//! client can subscribe before the first message; the trial's [`TrialMcap`] then logs every
//! message once, to its file and to the server alike, so the file is byte for byte the file
//! written without a live view.
//!
//! [`TrialMcap`]: crate::mcap_out::TrialMcap

use std::net::SocketAddr;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use foxglove::websocket::{Capability, ChannelView, Client, ServerListener};
use foxglove::{Context, WebSocketServerHandle};

use crate::error::{Error, Result};
use crate::mcap_out::TrialChannels;
use crate::replay::MapChannels;

/// Where `--live` serves without an address: loopback only, Foxglove's usual port.
pub const DEFAULT_ADDRESS: &str = "127.0.0.1:8765";

/// Counts subscriptions, so [`LiveServer::wait_for_subscriber`] can wait for a client that is
/// ready to receive.
#[derive(Debug, Default)]
struct Subscriptions {
    count: Mutex<usize>,
    changed: Condvar,
}

impl ServerListener for Subscriptions {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        if let Ok(mut count) = self.count.lock() {
            *count += 1;
            self.changed.notify_all();
        }
    }
}

/// The server, shared with the streams that broadcast its time; `None` once stopped.
type SharedHandle = Arc<Mutex<Option<WebSocketServerHandle>>>;

/// A running Foxglove WebSocket server with a context of its own.
pub struct LiveServer {
    context: Arc<Context>,
    handle: SharedHandle,
    address: SocketAddr,
    subscriptions: Arc<Subscriptions>,
}

impl std::fmt::Debug for LiveServer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveServer")
            .field("address", &self.address)
            .finish_non_exhaustive()
    }
}

impl LiveServer {
    /// Starts a server named `name` on `address` (`HOST:PORT` with a numeric host, e.g.
    /// `127.0.0.1:8765`; port 0 picks a free one, see [`address`](Self::address)).
    ///
    /// Errors ([`Error::Invalid`] about `option`) if the address does not parse, and
    /// ([`Error::Foxglove`], naming the address) if it cannot be bound, e.g. because the port
    /// is in use.
    pub fn bind(address: &str, name: &str, option: &'static str) -> Result<Self> {
        let requested: SocketAddr = address.parse().map_err(|e| {
            Error::option(
                option,
                format!(
                    "{option} {address:?} is not an address HOST:PORT with a numeric host, \
                     e.g. {DEFAULT_ADDRESS}: {e}"
                ),
            )
        })?;
        let context = Context::new();
        let subscriptions = Arc::new(Subscriptions::default());
        let handle = context
            .websocket_server()
            .name(name)
            .bind(requested.ip().to_string(), requested.port())
            .capabilities([Capability::Time])
            .listener(subscriptions.clone())
            .start_blocking()
            .map_err(|source| Error::Foxglove {
                context: format!("cannot serve the live view on {requested}"),
                source,
            })?;
        let address = SocketAddr::new(requested.ip(), handle.port());
        Ok(LiveServer {
            context,
            handle: Arc::new(Mutex::new(Some(handle))),
            address,
            subscriptions,
        })
    }

    /// The address the server listens on (with the port it got when 0 was asked for).
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.handle
            .lock()
            .ok()
            .and_then(|h| h.as_ref().map(WebSocketServerHandle::client_count))
            .unwrap_or(0)
    }

    /// Blocks until some client has subscribed to a channel (Foxglove subscribes as soon as it
    /// has the advertisements; call [`stream`](Self::stream) first so there are channels),
    /// then a moment longer for the rest of its subscriptions.
    pub fn wait_for_subscriber(&self) {
        self.wait_for_first_subscription();
        std::thread::sleep(Duration::from_millis(250));
    }

    fn wait_for_first_subscription(&self) {
        let Ok(mut count) = self.subscriptions.count.lock() else {
            return;
        };
        while *count == 0 {
            match self
                .subscriptions
                .changed
                .wait_timeout(count, Duration::from_millis(200))
            {
                Ok((guard, _)) => count = guard,
                Err(_) => return,
            }
        }
    }

    /// The channels of one trial on this server, advertised from now on; `speed` paces the
    /// trial at that many simulated seconds per wall-clock second (`None`: as fast as it runs).
    ///
    /// Errors if `speed` is not a positive finite number.
    pub fn stream(&self, speed: Option<f64>) -> Result<LiveStream> {
        Ok(LiveStream {
            link: self.link(speed)?,
            context: self.context.clone(),
            channels: TrialChannels::new(&self.context),
        })
    }

    fn link(&self, speed: Option<f64>) -> Result<LiveLink> {
        if let Some(s) = speed
            && !(s.is_finite() && s > 0.0)
        {
            return Err(Error::option(
                "--live-speed",
                format!(
                    "--live-speed must be a positive number of simulated seconds per second, \
                     got {s}"
                ),
            ));
        }
        Ok(LiveLink {
            server: self.handle.clone(),
            pacer: Pacer {
                speed,
                origin: None,
            },
        })
    }

    /// The channels of `uibo replay`'s `map.mcap` on this server, advertised from now on,
    /// paced as [`stream`](Self::stream) paces.
    ///
    /// Errors if `speed` is not a positive finite number.
    pub fn map_stream(&self, speed: Option<f64>) -> Result<MapStream> {
        Ok(MapStream {
            link: self.link(speed)?,
            channels: MapChannels::new(&self.context),
        })
    }

    /// Stops the server (clients see the connection close) and waits until it has; streams
    /// still alive stop broadcasting.
    pub fn stop(self) {
        let handle = self.handle.lock().ok().and_then(|mut h| h.take());
        if let Some(handle) = handle {
            handle.stop().wait_blocking();
        }
    }
}

/// One trial's channels on a [`LiveServer`], for
/// [`TrialMcap::start_streamed`](crate::mcap_out::TrialMcap::start_streamed).
pub struct LiveStream {
    pub(crate) context: Arc<Context>,
    pub(crate) channels: TrialChannels,
    pub(crate) link: LiveLink,
}

impl std::fmt::Debug for LiveStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveStream")
            .field("speed", &self.link.pacer.speed)
            .finish_non_exhaustive()
    }
}

/// The channels of `uibo replay`'s map on a [`LiveServer`], for
/// [`replay_streamed`](crate::replay::replay_streamed).
pub struct MapStream {
    pub(crate) channels: MapChannels,
    pub(crate) link: LiveLink,
}

impl std::fmt::Debug for MapStream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapStream")
            .field("speed", &self.link.pacer.speed)
            .finish_non_exhaustive()
    }
}

/// What a streamed trial needs of its server besides the channels: the time broadcast and the
/// pacing.
pub(crate) struct LiveLink {
    server: SharedHandle,
    pacer: Pacer,
}

impl LiveLink {
    /// Waits (when paced) until simulated time `stamp` (ns) is due, then tells the clients the
    /// time is `stamp`.
    pub(crate) fn advance(&mut self, stamp: u64) {
        self.pacer.wait_until(stamp);
        if let Ok(server) = self.server.lock()
            && let Some(server) = server.as_ref()
        {
            server.broadcast_time(stamp);
        }
    }
}

/// Paces simulated time against the wall clock.
#[derive(Debug)]
struct Pacer {
    speed: Option<f64>,
    /// The wall-clock instant and simulated time (ns) of the first stamp.
    origin: Option<(Instant, u64)>,
}

impl Pacer {
    /// Sleeps until `origin wall + (stamp − origin stamp) / speed`.
    fn wait_until(&mut self, stamp: u64) {
        let Some(speed) = self.speed else {
            return;
        };
        let (wall, first) = *self.origin.get_or_insert((Instant::now(), stamp));
        let due = wall + Duration::from_secs_f64(stamp.saturating_sub(first) as f64 / 1e9 / speed);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
    use super::*;

    #[test]
    fn a_taken_port_is_an_error_naming_the_address() {
        let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let address = taken.local_addr().unwrap().to_string();
        let e = LiveServer::bind(&address, "uibo test", "--live").unwrap_err();
        let text = e.chain();
        assert!(text.contains(&address), "{text}");
        assert_eq!(
            e.io_error().map(std::io::Error::kind),
            Some(std::io::ErrorKind::AddrInUse),
            "{text}"
        );
        let e = LiveServer::bind("localhost", "uibo test", "--live").unwrap_err();
        assert!(e.chain().contains("--live \"localhost\""), "{}", e.chain());
    }

    #[test]
    fn port_zero_gets_a_free_port_on_loopback() {
        let server = LiveServer::bind("127.0.0.1:0", "uibo test", "--live").unwrap();
        let address = server.address();
        assert!(address.ip().is_loopback() && address.port() != 0);
        assert_eq!(server.clients(), 0);
        assert!(server.stream(Some(0.0)).is_err());
        assert!(server.stream(Some(f64::NAN)).is_err());
        // a stream still alive does not keep the server running, and no longer broadcasts
        let mut alive = server.stream(None).unwrap();
        server.stop();
        alive.link.advance(1);
        // stopped: the port is free again (the listener closes on the server's runtime)
        let free = (0..100).any(|_| {
            std::thread::sleep(Duration::from_millis(20));
            std::net::TcpListener::bind(address).is_ok()
        });
        assert!(free, "{address} still taken after stop");
    }

    #[test]
    fn the_pacer_keeps_simulated_time_at_the_asked_speed() {
        let mut pacer = Pacer {
            speed: Some(100.0),
            origin: None,
        };
        let start = Instant::now();
        pacer.wait_until(5_000_000_000);
        // 1 simulated second later at 100x: 10 ms of wall clock
        pacer.wait_until(6_000_000_000);
        let waited = start.elapsed();
        assert!(waited >= Duration::from_millis(10), "{waited:?}");
        let mut unpaced = Pacer {
            speed: None,
            origin: None,
        };
        let start = Instant::now();
        unpaced.wait_until(0);
        unpaced.wait_until(1_000_000_000_000);
        assert!(start.elapsed() < Duration::from_secs(1));
    }
}
